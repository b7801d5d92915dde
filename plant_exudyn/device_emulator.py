"""A device on the loopback interface: the plant core behind the DeviceBridge protocol
(``cosim_common.device_protocol``), a separate real-time process with its own clock.

What it does, on its own monotonic clock (``device_time``, s since it started):

* a HELLO starts a session: the plant is rebuilt at the HELLO's time and its initial state
  answered;
* a COMMAND of the next ``seq`` is integrated over its step (the plant core, inputs held
  as the WristPlant FMU holds them) and answered with the state at t + h; a repeated
  ``seq`` (the host resent it) is answered from the cache, never integrated twice; a
  command that arrives later than two steps after the previous one sets STATUS_LATE_COMMAND
  and counts in ``late_commands``;
* its watchdog, armed by a session's first command: no command for ``watchdog`` seconds puts it in its safe
  state: zero exoskeleton torque, the plant free-running in real time on the device's clock
  (one step per ``step_size``), every answer flagged STATUS_SAFE, until the next HELLO;
* impairments, after the first ``impair_after`` commands of a session: each datagram, either
  way, is lost with probability ``loss``; each answer leaves ``latency`` plus a uniform
  ``[0, jitter]`` seconds late (so answers may overtake each other);
* it stops by itself: after ``sessions`` sessions ended (BYE), after ``idle_exit`` seconds
  without a datagram, after ``max_duration`` seconds, or (a crash, for tests) at its
  ``exit_after``-th command without answering it.

Integrating a step as its command arrives is what a real-time plant simulator can do and a
real device cannot (its state at t + h exists only at t + h): the host's master keeps the
loop on the wall clock (``tremorsim run --realtime``), the device's clock says how well.
"""
from __future__ import annotations

import heapq
import ipaddress
import random
import socket
import time
from dataclasses import dataclass, field

from cosim_common import device_protocol as proto
from cosim_common.settings import ProblemList, setting
from plant_exudyn.settings import PlantSettings


@dataclass
class EmulatorSettings:
    """The emulated device's link, clock and impairments (SI units)."""

    host: str = setting("127.0.0.1", "", "loopback address to listen on (127.0.0.0/8 only)")
    port: int = setting(50240, "", "UDP port, [0, 65535] (0: any free port, printed at start)")
    watchdog: float = setting(0.1, "s", "no command for this long in a session: safe state, (0, 60]")
    latency: float = setting(0.0, "s", "added to every answer, [0, 1]")
    jitter: float = setting(0.0, "s", "uniform [0, jitter] added to every answer, [0, 1]")
    loss: float = setting(0.0, "1", "probability that a datagram (either way) is lost, [0, 1]")
    impair_after: int = setting(0, "", "commands of a session before latency, jitter and loss apply, >= 0")
    exit_after: int = setting(0, "", "crash (exit without answering) at this command of a session; 0: never")
    sessions: int = setting(0, "", "exit after this many sessions ended (BYE); 0: never")
    idle_exit: float = setting(0.0, "s", "exit after this long without a datagram; 0: never, [0, 3600]")
    max_duration: float = setting(0.0, "s", "exit after this long in all; 0: never, [0, 86400]")
    seed: int = setting(0, "", "seed of the loss and jitter draws")

    def validate(self) -> list[str]:
        p = ProblemList()
        try:
            loopback = ipaddress.IPv4Address(self.host).is_loopback
        except (ipaddress.AddressValueError, ValueError, TypeError):
            loopback = False
        if not loopback:
            p.append(f"host must be an IPv4 loopback address (127.0.0.1), got {self.host!r}")
        p.check_integers(self, (("port", 0, 65535), ("impair_after", 0, 2**31), ("exit_after", 0, 2**31),
                                ("sessions", 0, 2**31), ("seed", 0, 2**32 - 1)))
        p.check_range("watchdog", self.watchdog, 0.0, 60.0, "s", low_open=True)
        p.check_range("latency", self.latency, 0.0, 1.0, "s")
        p.check_range("jitter", self.jitter, 0.0, 1.0, "s")
        p.check_range("loss", self.loss, 0.0, 1.0)
        p.check_range("idle_exit", self.idle_exit, 0.0, 3600.0, "s")
        p.check_range("max_duration", self.max_duration, 0.0, 86400.0, "s")
        return p

    def validate_or_raise(self) -> None:
        ProblemList(self.validate()).raise_if_any("device emulator settings")


@dataclass
class EmulatorSummary:
    """What the emulator did, for its log line at exit."""

    reason: str = ""
    sessions: int = 0
    commands: int = 0
    answers: int = 0
    resends_answered: int = 0
    dropped_in: int = 0
    dropped_out: int = 0
    late_commands: int = 0
    watchdog_trips: int = 0
    invalid: int = 0
    notes: list[str] = field(default_factory=list)


class _Session:
    def __init__(self, header: proto.Header, step_size: float, plant, now_ns: int):
        self.id = header.session
        self.step_size = step_size
        self.plant = plant
        self.seq = 0
        self.t_sim = header.t_sim
        self.state = tuple(float(v) for v in plant.state)
        self.commands = 0
        self.late_commands = 0
        self.last_command_ns = now_ns
        self.status = 0
        self.safe_tick_ns = 0


class DeviceEmulator:
    """Bind at construction (``port`` then holds the real port), then ``serve()``."""

    def __init__(self, settings: EmulatorSettings | None = None, plant_settings: PlantSettings | None = None):
        self.settings = settings if settings is not None else EmulatorSettings()
        self.settings.validate_or_raise()
        self.plant_settings = plant_settings if plant_settings is not None else PlantSettings()
        self.plant_settings.validate_or_raise()
        self._random = random.Random(self.settings.seed)
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._socket.bind((self.settings.host, self.settings.port))
        self.port = self._socket.getsockname()[1]
        self._epoch_ns = time.monotonic_ns()
        self._outbox: list[tuple[int, int, bytes, tuple]] = []
        self._sent = 0
        self.session: _Session | None = None
        self.summary = EmulatorSummary()

    def device_time(self, now_ns: int) -> float:
        return (now_ns - self._epoch_ns) * 1e-9

    def _impaired(self) -> bool:
        return self.session is not None and self.session.commands > self.settings.impair_after

    def serve(self, log=print) -> EmulatorSummary:
        """Answer datagrams until a stop condition (see the module); returns the summary."""
        s, sock, summary = self.settings, self._socket, self.summary
        last_datagram_ns = self._epoch_ns
        try:
            while True:
                now = time.monotonic_ns()
                if s.max_duration and now - self._epoch_ns >= s.max_duration * 1e9:
                    summary.reason = f"max_duration {s.max_duration:g} s reached"
                    break
                if s.idle_exit and now - last_datagram_ns >= s.idle_exit * 1e9:
                    summary.reason = f"no datagram for idle_exit = {s.idle_exit:g} s"
                    break
                self._flush(now)
                self._run_watchdog(now, log)
                sock.settimeout(max(0.0, (self._next_event(now, last_datagram_ns) - now) * 1e-9))
                try:
                    datagram, sender = sock.recvfrom(256)
                except socket.timeout:
                    continue
                now = last_datagram_ns = time.monotonic_ns()
                if self._impaired() and self._random.random() < s.loss:
                    summary.dropped_in += 1
                    continue
                if not self._handle(datagram, sender, now, log):
                    break
        finally:
            sock.close()
        return summary

    def _next_event(self, now: int, last_datagram_ns: int) -> int:
        s, candidates = self.settings, [now + 100_000_000]
        if self._outbox:
            candidates.append(self._outbox[0][0])
        session = self.session
        if session is not None and session.commands:
            candidates.append(session.safe_tick_ns if session.status & proto.STATUS_SAFE
                              else session.last_command_ns + int(s.watchdog * 1e9))
        if s.idle_exit:
            candidates.append(last_datagram_ns + int(s.idle_exit * 1e9))
        if s.max_duration:
            candidates.append(self._epoch_ns + int(s.max_duration * 1e9))
        return min(candidates)

    def _flush(self, now: int) -> None:
        while self._outbox and self._outbox[0][0] <= now:
            _, _, datagram, address = heapq.heappop(self._outbox)
            self._socket.sendto(datagram, address)

    def _answer(self, session: _Session, echo_ns: int, receive_ns: int, address) -> None:
        s, now = self.settings, time.monotonic_ns()
        report = proto.StateReport(self.device_time(now), receive_ns - self._epoch_ns, session.status,
                                   session.late_commands, session.state)
        datagram = proto.pack_state(session.id, session.seq, session.t_sim, now, echo_ns, report)
        self.summary.answers += 1
        if self._impaired():
            if self._random.random() < s.loss:
                self.summary.dropped_out += 1
                return
            delay = s.latency + s.jitter * self._random.random()
        else:
            delay = 0.0
        if delay <= 0.0 and not self._outbox:
            self._socket.sendto(datagram, address)
            return
        self._sent += 1
        heapq.heappush(self._outbox, (now + int(delay * 1e9), self._sent, datagram, address))
        self._flush(time.monotonic_ns())

    def _run_watchdog(self, now: int, log) -> None:
        session = self.session
        if session is None or not session.commands:
            return
        h_ns = int(session.step_size * 1e9)
        if not session.status & proto.STATUS_SAFE:
            if now - session.last_command_ns < self.settings.watchdog * 1e9:
                return
            session.status |= proto.STATUS_SAFE
            session.safe_tick_ns = now
            self.summary.watchdog_trips += 1
            log(f"device time {self.device_time(now):.3f} s: no command for {self.settings.watchdog:g} s "
                f"(watchdog), safe state: zero exo torque, the plant free-running from t = {session.t_sim:g} s")
        while session.safe_tick_ns <= now:  # free run on the device's clock
            session.state = tuple(float(v) for v in session.plant.make_step(session.plant.time + session.step_size, (0.0, 0.0)))
            session.t_sim += session.step_size
            session.safe_tick_ns += h_ns

    def _handle(self, datagram: bytes, sender, now: int, log) -> bool:
        """Act on one datagram; False when the emulator must stop."""
        from plant_exudyn.simulator import WristPlantSimulator

        summary = self.summary
        try:
            header, payload = proto.unpack(datagram)
        except proto.ProtocolError as exc:
            summary.invalid += 1
            if summary.invalid <= 10:
                log(f"ignored an invalid datagram from {sender[0]}:{sender[1]}: {exc}")
            return True
        if header.type == proto.HELLO:
            step_size = payload[0]
            if not 0.0 < step_size <= 1.0:
                summary.invalid += 1
                log(f"ignored a HELLO with step size {step_size!r} s (must be in (0, 1])")
                return True
            plant = WristPlantSimulator(self.plant_settings, start_time=header.t_sim)
            self.session = _Session(header, step_size, plant, time.monotonic_ns())
            summary.sessions += 1
            self._answer(self.session, header.send_ns, now, sender)
            return True
        session = self.session
        if session is None or header.session != session.id:
            summary.invalid += 1
            return True
        if header.type == proto.BYE:
            self.session = None
            if self.settings.sessions and summary.sessions >= self.settings.sessions:
                summary.reason = f"{summary.sessions} session(s) ended"
                return False
            return True
        if header.type != proto.COMMAND:
            summary.invalid += 1
            return True
        if header.seq == session.seq and header.seq > 0:  # a resend: its step is already done
            summary.resends_answered += 1
            self._answer(session, header.send_ns, now, sender)
            return True
        if header.seq != session.seq + 1:
            summary.invalid += 1
            return True
        session.commands += 1
        summary.commands += 1
        if self.settings.exit_after and session.commands >= self.settings.exit_after:
            summary.reason = f"exit_after: crashed at command {session.commands} as asked"
            return False
        if not session.status & proto.STATUS_SAFE:
            *torques, step_size = payload
            if now - session.last_command_ns > 2 * step_size * 1e9 and session.seq > 0:
                session.status |= proto.STATUS_LATE_COMMAND
                session.late_commands += 1
                summary.late_commands += 1
            else:
                session.status &= ~proto.STATUS_LATE_COMMAND
            session.last_command_ns = now
            state = session.plant.make_step(session.plant.time + step_size, torques[0:2], torques[2:4], torques[4:6], torques[6:8])
            session.state = tuple(float(v) for v in state)
            session.t_sim = session.plant.time
        session.seq = header.seq
        self._answer(session, header.send_ns, now, sender)
        return True
