"""The device bridge's UDP packet format (docs/device_protocol.md is the lab's reference).

Every packet is one UDP datagram, little-endian, fixed size, a 40-byte header then a
payload whose layout the packet type fixes:

    header  magic "TCDB", version u16, type u16, session u32, seq u32,
            t_sim f64 (s), send_ns u64 (sender's monotonic clock, ns), echo_ns u64

* ``HELLO`` (host -> device): payload step_size f64 (s). Starts a session (``session`` is
  the host's random id) at simulation time ``t_sim``; the device resets and answers a
  ``STATE`` with seq 0, its initial state.
* ``COMMAND`` (host -> device): the torques to hold over [t_sim, t_sim + step_size), eight
  f64 (N.m, N.m/s): tau_exo_rud, tau_exo_fe, tau_tremor_rud, tau_tremor_fe, tau_user_rud,
  tau_user_fe, dtau_tremor_rud, dtau_tremor_fe, then step_size f64 (s). A real device
  applies tau_exo and may ignore the rest (the emulator's patient).
* ``STATE`` (device -> host): the answer to the HELLO or COMMAND of the same ``seq``,
  ``echo_ns`` = that packet's ``send_ns`` (round trip on the host's clock), ``t_sim`` the
  time of the state (t + h after a COMMAND); payload device_time f64 (s on the device's
  clock since its start), receive_ns u64 (device clock), status u32 (``STATUS_*`` bits),
  late_commands u32, q_rud, q_fe (rad), dq_rud, dq_fe (rad/s) f64.
* ``BYE`` (host -> device): the session ends; no payload, no answer.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

MAGIC = b"TCDB"
VERSION = 1
HELLO, COMMAND, STATE, BYE = 1, 2, 3, 4
TYPE_NAMES = {HELLO: "HELLO", COMMAND: "COMMAND", STATE: "STATE", BYE: "BYE"}

# device status bits
STATUS_SAFE = 1          # the device's watchdog tripped: it holds zero exo torque until a new HELLO
STATUS_LATE_COMMAND = 2  # this command reached the device later than its watchdog after the previous one

HEADER = struct.Struct("<4sHHIIdQQ")
HELLO_PAYLOAD = struct.Struct("<d")
COMMAND_PAYLOAD = struct.Struct("<9d")
STATE_PAYLOAD = struct.Struct("<dQII4d")
SIZES = {HELLO: HEADER.size + HELLO_PAYLOAD.size, COMMAND: HEADER.size + COMMAND_PAYLOAD.size,
         STATE: HEADER.size + STATE_PAYLOAD.size, BYE: HEADER.size}
COMMAND_NAMES = ("tau_exo_rud", "tau_exo_fe", "tau_tremor_rud", "tau_tremor_fe",
                 "tau_user_rud", "tau_user_fe", "dtau_tremor_rud", "dtau_tremor_fe")


class ProtocolError(ValueError):
    """A datagram that is not a valid packet of this protocol (the message says why)."""


@dataclass(frozen=True)
class Header:
    type: int
    session: int
    seq: int
    t_sim: float
    send_ns: int
    echo_ns: int = 0


@dataclass(frozen=True)
class StateReport:
    """A ``STATE`` payload: the device's clock, status and state ``[q_rud, q_fe, dq_rud, dq_fe]``."""

    device_time: float
    receive_ns: int
    status: int
    late_commands: int
    state: tuple[float, float, float, float]


def pack_hello(session: int, t_sim: float, send_ns: int, step_size: float) -> bytes:
    return HEADER.pack(MAGIC, VERSION, HELLO, session, 0, t_sim, send_ns, 0) + HELLO_PAYLOAD.pack(step_size)


def pack_command(session: int, seq: int, t_sim: float, send_ns: int, torques, step_size: float) -> bytes:
    """``torques``: the eight values of ``COMMAND_NAMES`` in that order."""
    return (HEADER.pack(MAGIC, VERSION, COMMAND, session, seq, t_sim, send_ns, 0)
            + COMMAND_PAYLOAD.pack(*torques, step_size))


def pack_state(session: int, seq: int, t_sim: float, send_ns: int, echo_ns: int, report: StateReport) -> bytes:
    return (HEADER.pack(MAGIC, VERSION, STATE, session, seq, t_sim, send_ns, echo_ns)
            + STATE_PAYLOAD.pack(report.device_time, report.receive_ns, report.status,
                                 report.late_commands, *report.state))


def pack_bye(session: int, seq: int, t_sim: float, send_ns: int) -> bytes:
    return HEADER.pack(MAGIC, VERSION, BYE, session, seq, t_sim, send_ns, 0)


def unpack(datagram: bytes) -> tuple[Header, tuple | StateReport | None]:
    """Split a datagram into its header and payload: HELLO (step_size,), COMMAND (the eight
    torques, step_size), STATE a ``StateReport``, BYE None. Raises ProtocolError."""
    if len(datagram) < HEADER.size:
        raise ProtocolError(f"datagram of {len(datagram)} bytes is shorter than the {HEADER.size}-byte header")
    magic, version, kind, session, seq, t_sim, send_ns, echo_ns = HEADER.unpack_from(datagram)
    if magic != MAGIC:
        raise ProtocolError(f"bad magic {magic!r} (expected {MAGIC!r})")
    if version != VERSION:
        raise ProtocolError(f"protocol version {version} (this side speaks {VERSION})")
    if kind not in SIZES:
        raise ProtocolError(f"unknown packet type {kind}")
    if len(datagram) != SIZES[kind]:
        raise ProtocolError(f"{TYPE_NAMES[kind]} packet of {len(datagram)} bytes (expected {SIZES[kind]})")
    header = Header(kind, session, seq, t_sim, send_ns, echo_ns)
    if kind == HELLO:
        return header, HELLO_PAYLOAD.unpack_from(datagram, HEADER.size)
    if kind == COMMAND:
        return header, COMMAND_PAYLOAD.unpack_from(datagram, HEADER.size)
    if kind == STATE:
        device_time, receive_ns, status, late, *state = STATE_PAYLOAD.unpack_from(datagram, HEADER.size)
        return header, StateReport(device_time, receive_ns, status, late, tuple(state))
    return header, None
