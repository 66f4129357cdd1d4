"""VESC as the gateway's ESC family (can.esc_protocol = "vesc"): configuration, the frames of one
cycle against the VESC documentation's example, and the full loop on python-can's virtual bus with
emulated VESCs sending STATUS (the frames decoded here by hand with struct, not by gateway.vesc)."""

from __future__ import annotations

import struct
import tomllib

import pytest

from gateway import vesc
from gateway.config import parse_config
from gateway.safety import State
from uvms_fmu.errors import ConfigError

from test_gateway_config import mutate
from gateway_rig import EXAMPLE, Rig, example_dict

BASE = tomllib.loads(EXAMPLE.read_text())
IDS = [23, 24, 25, 26, 27, 28, 29, 30]  # VESC controller id of thruster 1..8
MAX_CURRENT, MAX_ERPM = 51.0, 20000.0


def make_dict(fmu_path="x.fmu", command="current"):
    d = example_dict(fmu_path)
    d["can"]["esc_protocol"] = "vesc"
    d["vesc"] = {"command": command, "max_current": MAX_CURRENT, "max_erpm": MAX_ERPM}
    for o, cid in zip(d["outputs"], IDS):
        o["esc_index"] = cid
    return d


def test_config():
    c = parse_config(make_dict(), "v.toml")
    assert c.can.esc_protocol == "vesc" and c.vesc.command == "current" and c.vesc.max_current == 51.0
    assert [o.esc_index for o in c.outputs] == IDS
    assert parse_config(BASE, "d.toml").can.esc_protocol == "dronecan" and parse_config(BASE, "d.toml").vesc is None
    cases = [(mutate(("can", "esc_protocol"), base=make_dict(), value="pwm"), "can.esc_protocol", "'pwm'"),
             (mutate(("vesc",), base=make_dict(), value=...), "vesc", "missing"),
             (mutate(("vesc", "command"), base=make_dict(), value="duty"), "vesc.command", "'duty'"),
             (mutate(("vesc", "max_erpm"), base=make_dict(command="rpm"), value=...), "vesc.max_erpm", "missing"),
             (mutate(("vesc", "max_current"), base=make_dict(), value=-1.0), "vesc.max_current", "-1.0"),
             (mutate(("outputs", 0, "esc_index"), base=make_dict(), value=255), "outputs[0].esc_index", "255"),
             (mutate(("vesc",), base=BASE, value={"command": "rpm"}), "vesc", "esc_protocol"),
             (mutate(("outputs", 0, "esc_index"), base=BASE, value=23), "outputs[0].esc_index", "23")]
    for d, field, text in cases:
        with pytest.raises(ConfigError) as ei:
            parse_config(d, "v.toml")
        assert ei.value.field == field and text in str(ei.value), str(ei.value)


def test_frames_of_a_cycle_match_the_documentation():
    # comm_can.md: "setting the current to 51 A on VESC ID 23: ID 0x0117, B0..B3 = 0x00 0x00 0xC7 0x38"
    assert vesc.encode_commands([(23, 1.0)], "current", max_current=51.0) == [(0x0117, bytes.fromhex("0000C738"))]
    # SET_RPM of -0.6 * 20000 = -12000 ERPM on VESC 5: (int32_t)-12000 = 0xFFFFD120
    assert vesc.encode_commands([(5, -0.6)], "rpm", max_erpm=20000.0) == [(0x0305, bytes.fromhex("FFFFD120"))]
    with pytest.raises(ValueError, match="max_erpm"):
        vesc.encode_commands([(5, 0.1)], "rpm")


class VescRig(Rig):
    """The Rig with emulated VESCs: STATUS in, SET_CURRENT / SET_RPM collected (by cycle)."""

    def esc_status(self):
        import can

        for k, cid in enumerate(IDS):
            if k in self.silent_escs:
                continue
            can_id, data = vesc.encode_status(cid, 1200, 2.5, 0.1)
            self.esc_bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=True))

    def collect(self):
        frames = {}
        while (msg := self.esc_bus.recv(timeout=0.0)) is not None:
            assert msg.is_extended_id and len(msg.data) == 4, msg
            command, cid = msg.arbitration_id >> 8, msg.arbitration_id & 0xFF
            frames[cid] = (command, struct.unpack(">i", bytes(msg.data))[0])
        if frames:
            self.raw_commands.append(frames)


@pytest.mark.parametrize("command", ["current", "rpm"])
def test_full_loop_on_the_virtual_bus(fmu, dialect, command):
    cfg = parse_config(make_dict(fmu, command), "v.toml")
    r = VescRig(cfg, dialect)
    # the wire value, in the firmware's arithmetic: (int32_t)(current * 1000.0), (int32_t)erpm
    want_cmd, wire = ((vesc.SET_CURRENT, lambda c: int(c * MAX_CURRENT * 1000.0)) if command == "current"
                      else (vesc.SET_RPM, lambda c: int(c * MAX_ERPM)))
    try:
        gw = r.gw
        gw.configure()
        for _ in range(3):
            r.cycle()
        # disarmed: one zero command per VESC per cycle, nothing else (no DroneCAN NodeStatus)
        assert len(r.raw_commands) == 3
        assert all(f == {cid: (want_cmd, 0) for cid in IDS} for f in r.raw_commands)
        r.arm()
        for _ in range(30):
            r.cycle()
        frames = r.raw_commands[-1]
        assert set(frames) == set(IDS) and all(c == want_cmd for c, _ in frames.values())
        for cid, (_, value) in frames.items():
            assert value == wire(gw.commands[cid])  # truncated toward zero, as the firmware
        assert any(v != 0 for _, v in frames.values())
        assert gw.stats["esc_status"] >= 8 * 6 and gw.failed_escs == set()
        # STATUS stops from the VESC of thruster 4: thruster failed, the FMU re-allocates
        r.silent_escs = {3}
        for _ in range(40):
            r.cycle()
        assert gw.failed_escs == {26} and gw.fmu.get(["thruster_enabled[4]"]) == [False]
        assert r.raw_commands[-1][26] == (want_cmd, 0) and gw.state is State.ARMED
        # a STATUS of the wrong length is counted, not fatal
        import can

        r.esc_bus.send(can.Message(arbitration_id=0x0917, data=b"\x00\x01", is_extended_id=True))
        r.cycle()
        assert gw.stats["can_rejected"] == 1 and gw.state is State.ARMED
        gw.deactivate()
        r.collect()
        assert r.raw_commands[-1] == {cid: (want_cmd, 0) for cid in IDS}
    finally:
        r.close()
