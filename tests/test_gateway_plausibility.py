"""One absurd sensor frame cannot take the controller out: values outside what the FMU accepts (the
pitch's 89 deg limit, or a configured inputs[].range) are rejected like NaN (the input goes stale),
and an FMU that did fail is loaded afresh at the next disarm, so the vehicle can be armed again.
(Found by benchmarks/fuzz_gateway.py: pitch ~1e17 rad made the FMU refuse its step for good.)"""

from __future__ import annotations

import math
import time

import pytest

from gateway.config import DEFAULT_RANGES, load_config
from gateway.safety import State
from gateway_rig import MovingRig, drain, sensor_messages, write_config
from uvms_fmu.errors import ConfigError


def test_ranges_in_the_config(tmp_path, fmu):
    cfg = load_config(write_config(tmp_path, fmu))
    pitch = next(i for i in cfg.inputs if i.fmu == "eta[5]")
    assert (pitch.lo, pitch.hi) == DEFAULT_RANGES["eta[5]"] and pitch.hi < math.radians(89.0)
    depth = next(i for i in cfg.inputs if i.fmu == "eta[3]")
    assert (depth.lo, depth.hi) == (-math.inf, math.inf)
    text = write_config(tmp_path, fmu).read_text().replace(
        'source = "LOCAL_POSITION_NED.z"', 'source = "LOCAL_POSITION_NED.z"\nrange = [-1.0, 300.0]')
    p = tmp_path / "ranged.toml"
    p.write_text(text)
    depth = next(i for i in load_config(p).inputs if i.fmu == "eta[3]")
    assert (depth.lo, depth.hi) == (-1.0, 300.0)
    for bad in ("[3.0, 1.0]", "[1.0]", '["a", 2]'):
        p.write_text(text.replace("range = [-1.0, 300.0]", f"range = {bad}"))
        with pytest.raises(ConfigError, match=r"inputs\[2\]\.range.*lo < hi"):
            load_config(p)


def test_an_absurd_pitch_is_rejected_and_the_gateway_stays_armed(tmp_path, fmu, dialect):
    rig = MovingRig(write_config(tmp_path, fmu), dialect)
    try:
        rig.gw.configure()
        rig.arm(5, check=False)
        assert rig.gw.state is State.ARMED
        before = rig.gw.stats["sensor_rejected"]
        rig.gcs.mav.send(dialect.MAVLink_attitude_message(int(rig.now * 1000), 0.0, 1e17, 0.1, 0, 0, 0))
        for _ in range(5):
            rig.cycle()
        assert rig.gw.stats["sensor_rejected"] == before + 1
        assert rig.gw.fmu_failed is None and rig.gw.state is State.ARMED
        assert abs(rig.gw.values["eta[5]"]) < 0.1  # the good frames' pitch
    finally:
        rig.close()


def test_a_failed_fmu_is_reloaded_at_disarm_and_can_be_armed_again(tmp_path, fmu, dialect):
    rig = MovingRig(write_config(tmp_path, fmu), dialect)
    try:
        rig.gw.configure()
        rig.arm(check=False)
        assert rig.gw.state is State.ARMED
        # a value past the bus checks (set directly): the FMU itself refuses the step
        rig.gw.values["eta[5]"] = math.radians(89.5)
        rig.gw.cycle(rig.now)
        assert rig.gw.fmu_failed and "FMU error" in rig.gw.fmu_failed
        assert rig.gw.state is State.FAILSAFE and all(c == 0.0 for c in rig.gw.commands)
        rig.command(True)  # refused while the FMU is in error
        rig.cycle()
        assert rig.gw.state is not State.ARMED
        rig.command(False)
        rig.cycle()
        assert rig.gw.fmu_failed is None
        assert any("FMU reloaded" in e for e in rig.gw.errors)
        rig.command(True)
        for _ in range(3):
            rig.cycle()
        assert rig.gw.state is State.ARMED and rig.gw.stats["fmu_steps"] > 2
    finally:
        rig.close()


# --------------------------------------------------------------------------- stalls and frozen streams
def test_stall_detector_logic():
    from gateway.safety import StallDetector

    d = StallDetector([0, 1, 2], timeout=0.5, min_command=0.15)
    d.update(1, 0, 0.3, 0.0)
    d.update(2, 0, 0.1, 0.0)  # below min_command: a motor at rest is no stall
    d.update(0, 800, 0.3, 0.0)  # turning
    assert d.stalled(0.4) == set()
    d.update(1, 0, 0.3, 0.45)
    assert d.stalled(0.51) == {1}
    d.update(1, 900, 0.3, 0.6)  # latched: it is commanded 0 from now on, so it cannot show it turns
    assert d.stalled(0.7) == {1}
    d.update(0, 0, -0.4, 1.0)
    d.update(0, 500, -0.4, 1.2)  # turning again before the timeout: not a stall
    assert d.stalled(2.0) == {1}
    d.reset()
    assert d.stalled(3.0) == set()
    with pytest.raises(ValueError, match="timeout"):
        StallDetector([0], 0.0, 0.1)


def test_freeze_tracker_logic():
    from gateway.safety import FreezeTracker

    f = FreezeTracker({"eta[4]": 0.2})
    for k in range(5):
        f.update("eta[4]", 0.01 * k, 0.1 * k)
        f.update("eta[3]", 1.0, 0.1 * k)  # not tracked
    assert f.problems(0.45) == []
    for k in range(5, 9):
        f.update("eta[4]", 0.04, 0.1 * k)  # the value of k = 4, repeated
    p = f.problems(0.8)
    assert len(p) == 1 and p[0].startswith("frozen input eta[4]: unchanged (0.04)")
    f.update("eta[4]", 0.05, 0.9)
    assert f.problems(0.95) == []


def _config_with(tmp_path, fmu, old, new):
    text = write_config(tmp_path, fmu).read_text()
    assert old in text, old
    p = tmp_path / f"cfg_{abs(hash(new)) % 10**8}.toml"
    p.write_text(text.replace(old, new, 1))
    return p


def test_a_stalled_motor_is_failed_and_reallocated(tmp_path, fmu, dialect):
    """esc.Status keeps coming from one ESC (the most loaded one) but reports rpm 0 from t = 0.3 s:
    after stall_timeout its thruster is failed, commanded 0, and thruster_enabled tells the FMU to
    re-allocate; the gateway stays armed. (The rig has no plant: the commands drift slowly.)"""
    cfg = _config_with(tmp_path, fmu, "esc_timeout = 0.3", "esc_timeout = 0.3\nstall_timeout = 0.2\nstall_command = 0.05")
    rig = MovingRig(cfg, dialect)
    victim = []
    rig.rpm = lambda i: 0 if (victim and i == victim[0] and rig.now >= 0.3) else 1500
    try:
        rig.gw.configure()
        rig.arm(10, check=False)
        assert rig.gw.state is State.ARMED and not rig.gw.failed_escs
        victim.append(max(range(8), key=lambda i: abs(rig.gw.commands[i])))
        assert abs(rig.gw.commands[victim[0]]) > 0.15
        while rig.now < 0.3 + 0.2 - 2 * rig.dt:
            rig.cycle()
        assert not rig.gw.failed_escs  # not before stall_timeout
        while rig.now < 0.3 + 0.2 + 0.05 + 2 * rig.dt:  # telemetry every 50 ms
            rig.cycle()
        assert rig.gw.failed_escs == {victim[0]}
        for _ in range(10):  # its command slews to 0 (safety.slew_rate)
            rig.cycle()
        assert rig.gw.failed_escs == {victim[0]}  # latched: commanded 0, it cannot show it turns
        assert rig.gw.commands[victim[0]] == 0.0 and rig.gw.state is State.ARMED
        thruster = next(o.thruster for o in rig.config.outputs if o.esc_index == victim[0])
        assert rig.gw.fmu.get([f"thruster_enabled[{thruster}]"])[0] == 0
    finally:
        rig.close()


def test_a_frozen_stream_puts_the_gateway_in_failsafe(tmp_path, fmu, dialect):
    """From t = 0.5 s the ATTITUDE stream keeps coming (time stamps count on) with the values of its
    last sample; the other streams stay live. The heading (it moves in the rig) is checked for
    freezing: failsafe, zero thrust, the reason named, within freeze_timeout + a cycle."""
    cfg = _config_with(tmp_path, fmu, 'source = "ATTITUDE.yaw"', 'source = "ATTITUDE.yaw"\nfreeze_timeout = 0.15')
    rig = MovingRig(cfg, dialect)
    frozen = []

    def sensors():
        for m in sensor_messages(dialect, rig.now):
            if m.get_type() == "ATTITUDE" and rig.now >= 0.5:
                if not frozen:
                    frozen.append((m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed, m.yawspeed))
                m = dialect.MAVLink_attitude_message(int(rig.now * 1000), *frozen[0])
            rig.gcs.mav.send(m)

    rig.sensors = sensors
    try:
        rig.gw.configure()
        rig.arm(0, check=False)
        while rig.now < 0.5:
            rig.cycle()
        assert rig.gw.state is State.ARMED
        t_freeze = rig.now
        while rig.now < 1.2 and rig.gw.state is not State.FAILSAFE:
            rig.cycle()
        assert rig.gw.state is State.FAILSAFE and all(c == 0.0 for c in rig.gw.commands)
        assert [r for r in rig.gw.reasons if r.startswith("frozen input eta[6]")], rig.gw.reasons
        assert rig.now - t_freeze <= 0.15 + 2 * rig.dt + 1e-9
    finally:
        rig.close()


def test_joint_command_at_its_own_rate_and_zeros_at_once(tmp_path, fmu, dialect):
    """joint_command.rate_hz = 20 on a 100 Hz loop: one JOINT_COMMAND every 5 cycles while armed;
    the zeros of a disarm go out in the cycle of the disarm, not at the next tick."""
    cfg = _config_with(tmp_path, fmu, "target_component = 0        # 0: every component of target_system",
                       "target_component = 0\nrate_hz = 20.0")
    rig = MovingRig(cfg, dialect)
    try:
        rig.gw.configure()
        rig.arm(check=False)
        drain(rig.gcs, "JOINT_COMMAND")
        for _ in range(50):
            rig.cycle()
        time.sleep(0.02)
        got = drain(rig.gcs, "JOINT_COMMAND")
        assert rig.gw.state is State.ARMED and 9 <= len(got) <= 11
        assert any(any(v != 0.0 for v in m.value[:4]) for m in got)
        rig.cycle()
        rig.command(False)
        rig.cycle()
        time.sleep(0.02)
        last = drain(rig.gcs, "JOINT_COMMAND")
        assert last and all(v == 0.0 for v in last[-1].value[:4])
    finally:
        rig.close()
