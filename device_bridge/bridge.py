"""The host side of the device link: one UDP datagram out and one back per communication
step, with sequence numbers, timestamps, resends and a watchdog.

Step semantics (FMI 2.0): ``step(t, h, torques)`` sends the torques to hold over
[t, t + h) as COMMAND ``seq = k`` and returns the device's state at t + h from the STATE of
the same ``seq``. Per step the bridge waits at most ``watchdog`` seconds; each ``timeout``
without the answer counts one lost packet and resends the command (the device answers a
repeated ``seq`` from its cache, it does not apply it twice). A STATE of an older ``seq``
(a late answer to a resend, or reordered) is dropped and counted stale, up to
``reorder_window`` steps old and ``max_stale`` per step; anything beyond, a STATE from the
future, a device in its safe state, a time that is not t + h, or no answer within the
watchdog raises ``DeviceError`` (the FMU turns it into fmi2Error).
"""
from __future__ import annotations

import ipaddress
import math
import random
import socket
import time
from dataclasses import dataclass

from cosim_common import device_protocol as proto
from cosim_common.settings import ProblemList, setting

TIME_TOLERANCE = 1e-9  # s, relative to max(1, |t|): the device must answer for t + h


class DeviceError(ValueError):
    """The device did not answer as the protocol requires (the message says what and when)."""


@dataclass
class BridgeSettings:
    """Where the device is and what the link tolerates (SI units)."""

    device_host: str = setting("127.0.0.1", "", "the device's IPv4 address")
    device_port: int = setting(50240, "", "the device's UDP port, [1, 65535]")
    step_size: float = setting(0.005, "s", "the communication step, told to the device in the HELLO; "
                               "every doStep must use it, (0, 1]")
    timeout: float = setting(0.004, "s", "wait for an answer before resending the command, (0, watchdog]")
    watchdog: float = setting(0.05, "s", "longest wait for a valid answer in one step; then fmi2Error, (0, 60]")
    connect_timeout: float = setting(5.0, "s", "wait for the answer to the HELLO at initialisation, (0, 60]")
    late_threshold: float = setting(0.001, "s", "an answer whose round trip is longer counts as late, (0, watchdog]")
    reorder_window: int = setting(8, "", "oldest stale answer (steps behind) dropped silently, [0, 1000]; "
                                  "older ones are an fmi2Error")
    max_stale: int = setting(16, "", "stale answers tolerated within one step, [0, 1000]")

    def validate(self) -> list[str]:
        p = ProblemList()
        try:
            address = ipaddress.IPv4Address(self.device_host)
        except (ipaddress.AddressValueError, ValueError, TypeError):
            p.append(f"device_host must be an IPv4 address such as 127.0.0.1, got {self.device_host!r}")
        else:
            if address.is_unspecified or address.is_multicast:
                p.append(f"device_host must be a unicast address, got {self.device_host!r}")
        p.check_integer("device_port", self.device_port, 1, 65535)
        p.check_range("step_size", self.step_size, 0.0, 1.0, "s", low_open=True)
        p.check_range("watchdog", self.watchdog, 0.0, 60.0, "s", low_open=True)
        watchdog = self.watchdog if isinstance(self.watchdog, float) and math.isfinite(self.watchdog) else 60.0
        p.check_range("timeout", self.timeout, 0.0, watchdog, "s (the watchdog)", low_open=True)
        p.check_range("late_threshold", self.late_threshold, 0.0, watchdog, "s (the watchdog)", low_open=True)
        p.check_range("connect_timeout", self.connect_timeout, 0.0, 60.0, "s", low_open=True)
        p.check_integers(self, (("reorder_window", 0, 1000), ("max_stale", 0, 1000)))
        return p

    def validate_or_raise(self) -> None:
        ProblemList(self.validate()).raise_if_any("device bridge settings")


@dataclass(frozen=True)
class LinkCounters:
    """Totals since the HELLO: timed-out tries (``lost``), answers slower than the late
    threshold (``late``), dropped answers of older steps (``stale``)."""

    lost: int
    late: int
    stale: int


class DeviceBridgeCore:
    """A session with one device: ``connect(t0)`` (HELLO), then ``make_step(t, torques)`` per
    communication step (the cores' step protocol, ``cosim_common.core``), ``close()`` (BYE)."""

    def __init__(self, settings: BridgeSettings | None = None):
        self.settings = settings if settings is not None else BridgeSettings()
        self.settings.validate_or_raise()
        self.address = (self.settings.device_host, self.settings.device_port)
        self.session = random.SystemRandom().randrange(1, 2**32)
        self.seq = 0
        self.lost = self.late = self.stale = 0
        self.round_trip = 0.0       # s, the last step's (host clock)
        self.device_time = 0.0      # s, the device's clock at its last answer
        self.device_status = 0
        self.time = 0.0             # s, the communication point of the device's last state
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._socket.connect(self.address)  # answers from anywhere else are not delivered

    @property
    def counters(self) -> LinkCounters:
        return LinkCounters(self.lost, self.late, self.stale)

    def connect(self, t0: float) -> tuple[float, ...]:
        """Start the session at ``t0`` (s); return the device's initial state
        [q_rud, q_fe, dq_rud, dq_fe] (rad, rad/s)."""
        self.seq = 0
        self.time = t0
        h = self.settings.step_size
        packet = lambda send_ns: proto.pack_hello(self.session, t0, send_ns, h)
        return self._exchange(packet, t0, self.settings.connect_timeout, self.settings.connect_timeout,
                              f"HELLO at t = {t0:g} s")

    def make_step(self, t: float, torques) -> tuple[float, ...]:
        """Send the eight ``COMMAND_NAMES`` torques for [time, t); return the state at ``t`` (s)."""
        start, h = self.time, self.settings.step_size
        if not math.isclose(t - start, h, rel_tol=1e-9):
            raise DeviceError(f"communicationStepSize must equal step_size = {h:g} s (the device's), "
                              f"got {t - start!r}")
        self.seq += 1
        seq = self.seq
        packet = lambda send_ns: proto.pack_command(self.session, seq, start, send_ns, torques, h)
        state = self._exchange(packet, t, self.settings.timeout, self.settings.watchdog,
                               f"COMMAND {seq} at t = {start:g} s")
        self.time = t
        return state

    def _exchange(self, make_packet, t_answer: float, timeout: float, watchdog: float, what: str):
        s = self.settings
        sock, seq = self._socket, self.seq
        start = time.monotonic()
        give_up, tries, stale_here = start + watchdog, 0, 0
        while True:
            now = time.monotonic()
            if now >= give_up:
                raise DeviceError(f"no valid answer from the device at {self.address[0]}:{self.address[1]} "
                                  f"to {what} within the watchdog of {watchdog:g} s ({tries} tries, "
                                  f"{timeout:g} s each; lost so far {self.lost})")
            if tries:
                self.lost += 1
            tries += 1
            self._send(make_packet(time.monotonic_ns()))
            try_end = min(time.monotonic() + timeout, give_up)
            while (wait := try_end - time.monotonic()) > 0:
                sock.settimeout(wait)
                try:
                    datagram = sock.recv(256)
                except socket.timeout:
                    break
                except ConnectionRefusedError:  # ICMP: nothing listens there (yet)
                    time.sleep(max(0.0, try_end - time.monotonic()))
                    break
                received_ns = time.monotonic_ns()
                try:
                    header, report = proto.unpack(datagram)
                except proto.ProtocolError as exc:
                    raise DeviceError(f"invalid datagram from the device while waiting for {what}: {exc}") from None
                if header.session != self.session:
                    continue  # an answer to an earlier session of this port
                if header.type != proto.STATE:
                    raise DeviceError(f"the device sent a {proto.TYPE_NAMES[header.type]} packet "
                                      f"while the bridge waited for the STATE of {what}")
                if header.seq < seq:
                    self._drop_stale(header.seq, seq, what)
                    stale_here += 1
                    if stale_here > s.max_stale:
                        raise DeviceError(f"{stale_here} stale answers while waiting for {what}: "
                                          f"reordering beyond max_stale = {s.max_stale}")
                    continue
                if header.seq > seq:
                    raise DeviceError(f"the device answered seq {header.seq}, never sent (waiting for {what})")
                return self._accept(header, report, received_ns, t_answer, what)

    def _send(self, packet: bytes) -> None:
        try:
            self._socket.send(packet)
        except ConnectionRefusedError:  # a pending ICMP error from an earlier send
            self._socket.send(packet)

    def _drop_stale(self, seq_got: int, seq_wanted: int, what: str) -> None:
        if seq_wanted - seq_got > self.settings.reorder_window:
            raise DeviceError(f"an answer {seq_wanted - seq_got} steps old (seq {seq_got}) arrived while "
                              f"waiting for {what}: reordering beyond reorder_window = "
                              f"{self.settings.reorder_window}")
        self.stale += 1

    def _accept(self, header, report: proto.StateReport, received_ns: int, t_answer: float, what: str):
        if report.status & proto.STATUS_SAFE:
            raise DeviceError(f"the device is in its safe state (its own watchdog tripped; zero exo torque) "
                              f"at device time {report.device_time:.6f} s; answer to {what}")
        if abs(header.t_sim - t_answer) > TIME_TOLERANCE * max(1.0, abs(t_answer)):
            raise DeviceError(f"the device answered {what} with the state at t = {header.t_sim:.9g} s, "
                              f"expected {t_answer:.9g} s")
        if not all(math.isfinite(v) for v in report.state):
            raise DeviceError(f"the device sent a non-finite state {list(report.state)} for {what}")
        self.round_trip = (received_ns - header.echo_ns) * 1e-9
        if self.round_trip > self.settings.late_threshold:
            self.late += 1
        self.device_time, self.device_status = report.device_time, report.status
        return report.state

    def close(self) -> None:
        """End the session (BYE, not acknowledged) and release the socket; safe to repeat."""
        if self._socket.fileno() < 0:
            return
        try:
            self._send(proto.pack_bye(self.session, self.seq, 0.0, time.monotonic_ns()))
        except OSError:
            pass
        self._socket.close()
