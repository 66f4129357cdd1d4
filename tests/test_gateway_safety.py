"""The gateway's safety logic without I/O: freshness, failsafe state machine, clamp + slew,
ESC telemetry watchdog, arming policy."""

import math

import pytest

from gateway.safety import (MAV_CMD_COMPONENT_ARM_DISARM, ArmDecision, ArmingPolicy, CommandShaper,
                            EscWatchdog, FailsafeMachine, FreshnessTracker, State, nan_outputs)


def test_freshness_missing_then_fresh_then_stale():
    f = FreshnessTracker({"eta[4]": 0.2, "eta[1]": 0.3})
    p = f.problems(0.0)
    assert p == ["missing input eta[4]: never received", "missing input eta[1]: never received"]
    f.mark("eta[4]", 0.0)
    f.mark("eta[1]", 0.0)
    f.mark("unknown[1]", 0.0)  # not tracked: ignored
    assert f.problems(0.2) == []  # exactly at the timeout: still fresh
    p = f.problems(0.25)
    assert len(p) == 1 and p[0].startswith("stale input eta[4]") and "timeout 0.2 s" in p[0]
    assert len(f.problems(0.31)) == 2
    f.mark("eta[4]", 0.3)
    assert [x.split(":")[0] for x in f.problems(0.31)] == ["stale input eta[1]"]


@pytest.mark.parametrize("bad", [0, -1, math.nan, math.inf])
def test_freshness_rejects_bad_timeouts(bad):
    with pytest.raises(ValueError, match="timeout"):
        FreshnessTracker({"x[1]": bad})


def test_failsafe_arm_refused_while_conditions_present():
    m = FailsafeMachine()
    assert m.state is State.DISARMED and m.reasons == ["disarmed"] and not m.output_allowed
    assert m.arm(["missing input eta[1]: never received"]) == ["missing input eta[1]: never received"]
    assert m.state is State.DISARMED
    assert m.arm([]) == [] and m.state is State.ARMED and m.reasons == [] and m.output_allowed


def test_failsafe_on_stale_input_latches_until_rearm():
    m = FailsafeMachine()
    m.arm()
    m.update([])
    assert m.output_allowed
    m.update(["stale input eta[4]: last received 0.300 s ago, timeout 0.2 s"])
    assert m.state is State.FAILSAFE and not m.output_allowed
    assert m.reasons[0].startswith("stale input eta[4]")
    m.update([])  # the input came back: still failsafe (latched)
    assert m.state is State.FAILSAFE
    m.update(["non-finite FMU output esc[1]"])  # further reasons are added
    assert len(m.reasons) == 2
    assert m.arm([]) == [] and m.state is State.ARMED and m.reasons == []


def test_failsafe_on_nan_from_fmu():
    m = FailsafeMachine()
    m.arm()
    reasons = nan_outputs({"esc[1]": 0.1, "esc[2]": math.nan, "esc[3]": math.inf})
    assert reasons == ["non-finite FMU output esc[2], esc[3]"]
    assert nan_outputs({"esc[1]": 0.1}) == []
    m.update(reasons)
    assert m.state is State.FAILSAFE and m.reasons == reasons


def test_disarm_zeroes_and_says_why():
    m = FailsafeMachine()
    m.arm()
    m.disarm("disarmed by system 255")
    assert m.state is State.DISARMED and m.reasons == ["disarmed by system 255"]
    m.update(["stale input x"])  # disarmed stays disarmed
    assert m.state is State.DISARMED
    assert [s for s, _ in m.transitions] == [State.ARMED, State.DISARMED]


def test_shaper_clamps_and_slews_and_zeroes_at_once():
    s = CommandShaper(3, limit=0.8, slew_rate=2.0)  # 0.02 per 10 ms
    out = s.shape([1.0, -1.0, 0.01], 0.01)
    assert out == pytest.approx([0.02, -0.02, 0.01])
    for _ in range(100):
        out = s.shape([1.0, -1.0, math.nan], 0.01)
    assert out == pytest.approx([0.8, -0.8, 0.0])  # clamped to the limit; NaN -> 0
    assert s.shape([-1.0, 1.0, 0.0], 0.01) == pytest.approx([0.78, -0.78, 0.0])
    assert s.zero() == [0.0, 0.0, 0.0] and s.last == [0.0, 0.0, 0.0]
    with pytest.raises(ValueError):
        s.shape([0.0], 0.01)
    with pytest.raises(ValueError):
        CommandShaper(1, limit=1.5)


def test_esc_watchdog_loss_marks_failed_and_recovers():
    w = EscWatchdog([0, 1, 2], timeout=0.5)
    w.start(0.0)
    assert w.failed(0.4) == set()
    w.seen(0, 0.4)
    w.seen(1, 0.4)
    w.seen(7, 0.4)  # not ours
    assert w.failed(0.6) == {2}
    assert w.failed(0.85) == {2}
    assert w.failed(0.95) == {0, 1, 2}
    w.seen(1, 1.05)
    assert w.failed(1.1) == {0, 2}


def test_arming_policy():
    p = ArmingPolicy(system_id=1, component_id=1, gcs_system_ids=frozenset({255}))
    arm = MAV_CMD_COMPONENT_ARM_DISARM
    assert p.decide(255, 1, 1, arm, 1.0) is ArmDecision.ARM
    assert p.decide(255, 1, 0, arm, 1.0) is ArmDecision.ARM  # component 0: every component
    assert p.decide(255, 1, 1, arm, 0.0) is ArmDecision.DISARM
    assert p.decide(42, 1, 1, arm, 1.0) is ArmDecision.DENY  # not a ground station
    assert p.decide(42, 1, 1, arm, 0.0) is ArmDecision.DENY
    assert p.decide(255, 2, 1, arm, 1.0) is ArmDecision.IGNORE  # another vehicle
    assert p.decide(255, 1, 5, arm, 1.0) is ArmDecision.IGNORE  # another component
    assert p.decide(255, 1, 1, 176, 1.0) is ArmDecision.IGNORE  # not arm / disarm
    assert p.decide(255, 1, 1, arm, 0.5) is ArmDecision.IGNORE


def test_output_mode_hold_only_for_a_lost_ground_station():
    from gateway.safety import GCS_LOST, Output, hold_possible, output_mode

    gcs = f"{GCS_LOST}: no HEARTBEAT from system ids [255] within 3 s"
    stale = "stale input eta[4]: last received 0.210 s ago, timeout 0.2 s"
    assert hold_possible([gcs]) and not hold_possible([]) and not hold_possible([gcs, stale])
    assert not hold_possible(["non-finite FMU output esc[2]"]) and not hold_possible(["FMU error: x"])
    for action in ("zero", "hold"):
        assert output_mode(State.ARMED, [], action) is Output.RUN
        assert output_mode(State.DISARMED, ["disarmed"], action) is Output.ZERO
        assert output_mode(State.FAILSAFE, [stale], action) is Output.ZERO
        assert output_mode(State.FAILSAFE, [gcs, stale], action) is Output.ZERO
    assert output_mode(State.FAILSAFE, [gcs], "zero") is Output.ZERO
    assert output_mode(State.FAILSAFE, [gcs], "hold") is Output.HOLD
    # reasons accumulate in a failsafe: a hold that meets a stale input falls back to zero for good
    m = FailsafeMachine()
    m.arm()
    m.update([gcs])
    assert output_mode(m.state, m.reasons, "hold") is Output.HOLD
    m.update([stale])
    m.update([gcs])
    assert output_mode(m.state, m.reasons, "hold") is Output.ZERO
