"""The device packet format against its byte-level description (docs/device_protocol.md),
and the bridge's rules against a scripted device (a plain UDP socket in this process)."""
import socket
import struct
import threading

import pytest

from cosim_common import device_protocol as proto
from device_bridge.bridge import BridgeSettings, DeviceBridgeCore, DeviceError

H = 0.005


def test_sizes_and_offsets_are_those_of_the_document():
    # offsets written out from the document's table, field by field
    command = bytearray(112)
    command[0:4] = b"TCDB"
    struct.pack_into("<H", command, 4, 1)
    struct.pack_into("<H", command, 6, 2)
    struct.pack_into("<I", command, 8, 0xDEADBEEF)
    struct.pack_into("<I", command, 12, 7)
    struct.pack_into("<d", command, 16, 0.035)
    struct.pack_into("<Q", command, 24, 123456789)
    struct.pack_into("<Q", command, 32, 0)
    for i, value in enumerate([1.5, -2.0, 0.1, -0.1, 0.0, 0.25, 3.0, -3.0]):
        struct.pack_into("<d", command, 40 + 8 * i, value)
    struct.pack_into("<d", command, 104, H)
    header, payload = proto.unpack(bytes(command))
    assert (header.type, header.session, header.seq, header.t_sim, header.send_ns) == (
        proto.COMMAND, 0xDEADBEEF, 7, 0.035, 123456789)
    assert payload == (1.5, -2.0, 0.1, -0.1, 0.0, 0.25, 3.0, -3.0, H)
    assert bytes(command) == proto.pack_command(0xDEADBEEF, 7, 0.035, 123456789,
                                                [1.5, -2.0, 0.1, -0.1, 0.0, 0.25, 3.0, -3.0], H)

    report = proto.StateReport(12.5, 999, proto.STATUS_LATE_COMMAND, 4, (0.1, -0.2, 0.3, -0.4))
    state = proto.pack_state(5, 7, 0.04, 1000, 123456789, report)
    assert len(state) == 96
    assert struct.unpack_from("<d", state, 40)[0] == 12.5
    assert struct.unpack_from("<Q", state, 48)[0] == 999
    assert struct.unpack_from("<II", state, 56) == (proto.STATUS_LATE_COMMAND, 4)
    assert struct.unpack_from("<4d", state, 64) == (0.1, -0.2, 0.3, -0.4)
    assert struct.unpack_from("<Q", state, 32)[0] == 123456789  # the echo
    assert len(proto.pack_hello(1, 0.0, 0, H)) == 48 and len(proto.pack_bye(1, 3, 0.0, 0)) == 40


@pytest.mark.parametrize("datagram, words", [
    (b"TCDB", "shorter than the 40-byte header"),
    (b"XXXX" + bytes(108), "bad magic"),
    (proto.pack_bye(1, 0, 0.0, 0)[:4] + struct.pack("<H", 9) + proto.pack_bye(1, 0, 0.0, 0)[6:], "version 9"),
    (proto.pack_command(1, 1, 0.0, 0, [0.0] * 8, H)[:-8], "COMMAND packet of 104 bytes (expected 112)"),
])
def test_invalid_datagrams_are_refused_with_the_reason(datagram, words):
    with pytest.raises(proto.ProtocolError, match=words.replace("(", r"\(").replace(")", r"\)")):
        proto.unpack(datagram)


class ScriptedDevice:
    """A UDP socket that answers each packet with whatever ``answer(header)`` returns
    (a list of datagrams, possibly empty)."""

    def __init__(self, answer):
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.socket.bind(("127.0.0.1", 0))
        self.socket.settimeout(0.05)
        self.port = self.socket.getsockname()[1]
        self.answer, self.received, self.running = answer, [], True
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while self.running:
            try:
                datagram, sender = self.socket.recvfrom(256)
            except socket.timeout:
                continue
            header, payload = proto.unpack(datagram)
            self.received.append(header)
            for out in self.answer(header, payload):
                self.socket.sendto(out, sender)

    def close(self):
        self.running = False
        self.thread.join()
        self.socket.close()


def state(header, seq=None, t_sim=None, status=0, q=(0.0, 0.0, 0.0, 0.0)):
    seq = header.seq if seq is None else seq
    t_sim = (header.t_sim + H if header.type == proto.COMMAND else header.t_sim) if t_sim is None else t_sim
    return proto.pack_state(header.session, seq, t_sim, 0, header.send_ns, proto.StateReport(0.0, 0, status, 0, q))


def bridge_with(answer, **settings):
    device = ScriptedDevice(answer)
    bridge = DeviceBridgeCore(BridgeSettings(device_port=device.port, **settings))
    return device, bridge


def test_a_lost_answer_is_resent_counted_and_its_late_copy_dropped_as_stale():
    seen = set()

    def answer(header, payload):
        if header.type == proto.COMMAND and header.seq == 1 and 1 not in seen:
            seen.add(1)
            return []                      # the first answer to command 1 is lost
        if header.type == proto.COMMAND and header.seq == 2:
            return [state(header, seq=1, t_sim=2 * H), state(header)]  # a stale copy first
        return [state(header, q=(float(header.seq), 0.0, 0.0, 0.0))]

    device, bridge = bridge_with(answer, timeout=0.01, watchdog=0.2)
    try:
        assert bridge.connect(0.0) == (0.0, 0.0, 0.0, 0.0)
        assert bridge.make_step(H, [0.0] * 8)[0] == 1.0
        bridge.make_step(2 * H, [0.0] * 8)
        assert (bridge.lost, bridge.stale) == (1, 1)
        assert [h.seq for h in device.received if h.type == proto.COMMAND] == [1, 1, 2]
    finally:
        bridge.close()
        device.close()


@pytest.mark.parametrize("rule, answer, words", [
    ("no answer", lambda h, p: [] if h.type == proto.COMMAND else [state(h)], "within the watchdog of 0.03 s"),
    ("future seq", lambda h, p: [state(h, seq=h.seq + (h.type == proto.COMMAND))], "answered seq 2, never sent"),
    ("safe state", lambda h, p: [state(h, status=proto.STATUS_SAFE if h.type == proto.COMMAND else 0)],
     "safe state"),
    ("wrong time", lambda h, p: [state(h, t_sim=h.t_sim + 2 * H if h.type == proto.COMMAND else None)],
     "expected 0.005 s"),
    ("too old", lambda h, p: [state(h, seq=0 if h.type == proto.COMMAND else h.seq)],
     "reordering beyond reorder_window = 0"),
])
def test_each_violation_is_a_device_error_naming_it(rule, answer, words):
    device, bridge = bridge_with(answer, timeout=0.01, watchdog=0.03, reorder_window=0)
    try:
        bridge.connect(0.0)
        with pytest.raises(DeviceError, match=words):
            bridge.make_step(H, [0.0] * 8)
    finally:
        bridge.close()
        device.close()


def test_settings_list_every_problem():
    with pytest.raises(ValueError) as info:
        DeviceBridgeCore(BridgeSettings(device_host="lab-device", device_port=0, timeout=0.1, watchdog=0.05))
    text = str(info.value)
    assert "device_host must be an IPv4 address" in text and "device_port must be an integer in [1, 65535]" in text
    assert "timeout must be in (0, 0.05] s" in text
