"""The HIL bench end to end: bench and gateway as two processes on python-can's udp_multicast bus and
MAVLink UDP, inside a private network namespace that the runner creates (hil/netns.py), in real
time. Skipped, with the reason, where namespaces cannot be created.

Run lengths (real time): experiment 2 at its full 60 s (not shortened: the criterion is about the
whole move and the settling after it); the fault runs on hil/station_keeping.toml as long as each
fault's outcome needs (8 to 20 s). About 3 minutes in all.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hil.netns import namespace_support
from hil.runner import read_plant_csv, run

OK, WHY = namespace_support()
pytestmark = pytest.mark.skipif(not OK, reason=f"private network namespaces unavailable: {WHY}")
STATION = "hil/station_keeping.toml"
QUIET = {f"autopilot.noise_{k}": 0.0 for k in ("position", "attitude", "velocity", "rate")}
#: Experiment 2 as close as a bus gets to what the co-simulation sees: no added latency, jitter or noise
#: (the scenario has none), and fresh samples: the autopilot and the arm stream at 250 Hz and the
#: bench's plant steps every 2 ms, while the gateway (the controller) runs at the scenario's 100 Hz as
#: in the co-simulation. With 100 Hz streams and the bench's 5 ms plant step, the samples the gateway
#: uses are ~10 ms old on average; the vehicle then runs about speed x age ahead of the reference and
#: the RMS error was 1.04-1.59x the co-simulation's (measured 2026-12-13, docs/hil.md).
EXP2 = {**QUIET, "autopilot.latency": 0.0, "autopilot.jitter": 0.0, "autopilot.attitude_hz": 250.0,
        "autopilot.local_position_hz": 250.0, "autopilot.odometry_hz": 250.0, "arm.joint_state_hz": 250.0,
        "bench.plant_dt": 0.002}


def _events(out: Path, name: str = "bench/events.jsonl") -> list[dict]:
    return [json.loads(x) for x in (out / name).read_text().splitlines() if x.strip()]


def _first(events, what, after=-1e9, **match):
    for e in events:
        if e["event"] == what and e["t"] >= after and all(e.get(k) == v for k, v in match.items()):
            return e
    return None


def _plant(out: Path):
    header, A = read_plant_csv(out / "bench" / "plant.csv")
    return {h: A[:, i] for i, h in enumerate(header)}, A


def _pos_err(p, t_from=0.0):
    m = p["t"] >= t_from
    return np.sqrt(p["eta_true_x"][m] ** 2 + p["eta_true_y"][m] ** 2 + p["eta_true_z"][m] ** 2)


def _motors(p):
    return np.column_stack([p[k] for k in p if k.startswith("esc_")])


def _raw_commands(can_log: Path, gateway_node: int = 10):
    """(wall time, cmd tuple) of every RawCommand from the gateway's node in a candump -L log."""
    from gateway import dronecan as dc

    r, out = dc.Reassembler(), []
    for line in can_log.read_text().splitlines():
        parts = line.split()
        if len(parts) < 3 or "#" not in parts[2]:
            continue
        ts = float(parts[0].strip("()"))
        cid, data = parts[2].split("#", 1)
        can_id = int(cid, 16)
        if can_id & 0x7F != gateway_node:
            continue
        res = r.feed(can_id, bytes.fromhex(data), ts)
        if isinstance(res, dc.Transfer) and res.data_type_id == dc.RAW_COMMAND_ID:
            out.append((ts, res.decode()))
    return out


# --------------------------------------------------------------------------- experiment 2
@pytest.fixture(scope="module")
def exp2(tmp_path_factory, fmu_dir):
    """The paper's experiment 2 (60 s, as the scenario: not shortened, the criterion is about the
    whole move and the settling after it) through the bus, once for the tests below, with the bench
    settings EXP2 (fresh samples, no added latency or noise; the buses' own latency stays);
    docs/hil.md gives the numbers with slower streams and latency."""
    out = tmp_path_factory.mktemp("hil") / "exp2"
    res = run("exp2_end_effector", out=out, settings=EXP2, fmu_dir=fmu_dir)
    h, c = res["hil"], res["cosim"]
    print(f"\nexp2: HIL ee final {h['ee_final']:.5f} m, RMS {h['ee_rms']:.5f} m; "
          f"co-simulation ee final {c['ee_final']:.5f} m, RMS {c['ee_rms']:.5f} m; ratio {h['ee_rms'] / c['ee_rms']:.3f}")
    return out, res


def test_exp2_reaches_the_end_effector_goal_through_the_bus(exp2):
    out, res = exp2
    assert res["status"]["bench_rc"] == 0 and res["status"]["gateway_rc"] == [0]
    assert _first(res["bench_events"], "goal_sent") is not None
    assert _first(res["bench_events"], "gateway_disarmed") is None  # no failsafe on the way
    assert res["hil"]["ee_final"] < 0.02


def test_exp2_rms_error_within_25_percent_of_the_cosimulation(exp2):
    """Same gains; the HIL error is taken against the reference the gateway's planner computed
    from the goal it received (hil.runner.hil_result)."""
    _, res = exp2
    h, c = res["hil"]["ee_rms"], res["cosim"]["ee_rms"]
    assert h <= 1.25 * c, f"HIL RMS {h:.6f} m vs co-simulation {c:.6f} m (ratio {h / c:.3f})"


def test_exp2_report_and_recordings(exp2):
    out, _ = exp2
    md = (out / "report" / "report.md").read_text()
    assert "dob (co-simulation)" in md and "dob (HIL)" in md
    assert (out / "report" / "exp2_end_effector_ee.png").stat().st_size > 10_000
    cmds = _raw_commands(out / "bench" / "can.log")  # every RawCommand the bench saw decodes
    assert len(cmds) > 0.95 * 60 * 100 and all(len(c) == 8 for _, c in cmds)
    rec = out / "gateway-1"
    assert (rec / "cycles.jsonl").stat().st_size > 0 and (rec / "mavlink.tlog").stat().st_size > 0
    assert "can.log" in {p.name for p in rec.iterdir()}


# --------------------------------------------------------------------------- faults
ESC_TIMEOUT = 0.2  # the generated gateway configuration's safety.esc_timeout (hil/gwconfig.py)
STALL_TIMEOUT, FREEZE_TIMEOUT = 0.3, 0.5  # hil/gwconfig.py defaults
SENSOR_TIMEOUT = 0.3  # its sensor freshness timeout
STATUS_PERIOD = 0.05  # its UVMS_CONTROLLER_STATUS / HEARTBEAT period (status_hz = 20)
CYCLE = 0.01  # the gateway's loop period (100 Hz) and the plant's step
SLACK = 0.05  # scheduling of two Python processes on a shared machine


def test_dead_esc_is_detected_reallocated_and_station_held(tmp_path, fmu_dir):
    """ESC 2 (thruster T3) stops answering and spinning at t = 5 s: the gateway marks exactly that
    thruster failed within its ESC timeout, stops commanding it, re-allocates over the other seven
    (stays armed), and the vehicle holds station within 0.1 m."""
    out = tmp_path / "dead_esc"
    res = run(STATION, out=out, duration=20.0, faults=[{"kind": "esc_dead", "t": 5.0, "esc": 2}],
              cosim=False, report=False, fmu_dir=fmu_dir)
    ev = res["bench_events"]
    start = _first(ev, "fault_start", kind="esc_dead")
    det = _first(ev, "gateway_failsafe_state", after=start["t"])
    assert det is not None and det["thruster_failed"] == 1 << 2 and det["failsafe_state"] == 1  # DEGRADED
    assert det["t"] - start["t"] <= ESC_TIMEOUT + STATUS_PERIOD + CYCLE + SLACK
    assert _first(ev, "gateway_disarmed", after=start["t"]) is None  # re-allocated, not stopped
    # after detection the gateway sends 0 to ESC 2 and keeps driving the others
    late = [c for ts, c in _raw_commands(out / "bench" / "can.log") if ts > det["wall"] + CYCLE + SLACK]
    assert len(late) > 100 and all(c[2] == 0 for c in late)
    assert all(any(c[i] != 0 for c in late) for i in (0, 1, 3, 4, 5, 6, 7))
    p, _ = _plant(out)
    err = _pos_err(p)
    print(f"dead ESC: detected after {det['t'] - start['t']:.3f} s, max position error {err.max():.4f} m")
    assert err.max() < 0.1


def _sensor_fault_zeroes_the_motors(tmp_path, fmu_dir, kind: str, timeout: float, label: str):
    """An ATTITUDE fault (`kind`) from t = 4 s: every ESC command is zero within `timeout` plus a
    cycle (and the plant step that applies it). Returns (events, fault start, the zero event, out)."""
    out = tmp_path / kind
    res = run(STATION, out=out, duration=7.0, faults=[{"kind": kind, "t": 4.0, "stream": "ATTITUDE"}],
              cosim=False, report=False, fmu_dir=fmu_dir)
    ev = res["bench_events"]
    start = _first(ev, "fault_start", kind=kind)
    zero = _first(ev, "motors_zero", after=start["t"])
    assert zero is not None
    delay = zero["t"] - start["t"]
    print(f"{label} ATTITUDE: all ESC commands zero {delay:.3f} s after the fault")
    assert delay <= timeout + CYCLE + CYCLE + SLACK
    return ev, start, zero, out


def test_stale_sensor_puts_the_gateway_in_failsafe_within_its_timeout(tmp_path, fmu_dir):
    """The ATTITUDE stream stops at t = 4 s: every ESC command is zero within the sensor timeout
    (0.3 s) plus one cycle, and the gateway says why (stale eta[4..6], nu[4..6])."""
    ev, start, zero, out = _sensor_fault_zeroes_the_motors(tmp_path, fmu_dir, "sensor_drop", SENSOR_TIMEOUT, "stale")
    assert _first(ev, "gateway_disarmed", after=start["t"]) is not None
    p, _ = _plant(out)
    assert not np.any(_motors(p)[p["t"] > zero["t"]])  # and they stay zero (re-arm is refused)
    log = (out / "gateway-1.log").read_text()
    assert "stale input eta[4]" in log and "stale input nu[6]" in log


def test_stalled_motor_is_detected_reallocated_and_station_held(tmp_path, fmu_dir):
    """ESC 4 (thruster T5, vertical, holding trim at ~0.26) stops spinning at t = 5 s but keeps sending
    esc.Status (rpm 0): the gateway marks that thruster failed within its stall timeout (0.3 s) plus a
    status period, re-allocates over the other seven (stays armed), and the vehicle holds within 0.1 m."""
    out = tmp_path / "stalled_esc"
    res = run(STATION, out=out, duration=15.0, faults=[{"kind": "esc_stalled", "t": 5.0, "esc": 4}],
              cosim=False, report=False, fmu_dir=fmu_dir)
    ev = res["bench_events"]
    start = _first(ev, "fault_start", kind="esc_stalled")
    det = _first(ev, "gateway_failsafe_state", after=start["t"])
    assert det is not None and det["thruster_failed"] == 1 << 4 and det["failsafe_state"] == 1  # DEGRADED
    assert det["t"] - start["t"] <= STALL_TIMEOUT + STATUS_PERIOD + CYCLE + SLACK
    assert _first(ev, "gateway_disarmed", after=start["t"]) is None
    late = [c for ts, c in _raw_commands(out / "bench" / "can.log") if ts > det["wall"] + 0.2]
    assert len(late) > 100 and all(c[4] == 0 for c in late)
    p, _ = _plant(out)
    err = _pos_err(p)
    print(f"stalled ESC: detected after {det['t'] - start['t']:.3f} s, max position error {err.max():.4f} m")
    assert err.max() < 0.1


def test_frozen_sensor_stream_puts_the_gateway_in_failsafe(tmp_path, fmu_dir):
    """The ATTITUDE stream keeps coming from t = 4 s but with the values of that instant: every ESC
    command is zero within the freeze timeout (0.5 s) plus a cycle, and the gateway says why."""
    _, _, _, out = _sensor_fault_zeroes_the_motors(tmp_path, fmu_dir, "sensor_freeze", FREEZE_TIMEOUT, "frozen")
    log = (out / "gateway-1.log").read_text()
    assert "frozen input eta[4]" in log or "frozen input eta[6]" in log


def test_killed_gateway_stops_every_thruster_and_a_restart_resumes_control(tmp_path, fmu_dir):
    """SIGKILL of the gateway at t = 6 s: every thruster at zero within the ESCs' command timeout;
    a new gateway 3 s later is armed by the ground station and brings the vehicle back to station.
    Nothing the killed gateway recorded before the kill is lost."""
    out = tmp_path / "kill"
    res = run(STATION, out=out, duration=20.0, faults=[{"kind": "gateway_kill", "t": 6.0, "restart_after": 3.0}],
              cosim=False, report=False, fmu_dir=fmu_dir)
    rev = {e["event"]: e for e in res["runner_events"] if e["event"] in ("gateway_killed",)}
    kill_mono = rev["gateway_killed"]["mono"]
    p, _ = _plant(out)
    esc_timeout = 0.25  # hil/bench_udp.toml [esc] command_timeout
    m = _motors(p)
    after = p["mono"] > kill_mono + esc_timeout + CYCLE + SLACK
    restart = [e for e in res["runner_events"] if e["event"] == "gateway_started" and e["index"] == 2][0]
    window = after & (p["mono"] < restart["mono"])
    assert window.sum() > 200 and not np.any(m[window])  # all eight at zero until the restart
    ev = res["bench_events"]
    zero = _first(ev, "motors_zero", after=6.0 - 0.1)
    print(f"killed gateway: motors zero {zero['mono'] - kill_mono:.3f} s after SIGKILL")
    assert zero["mono"] - kill_mono <= esc_timeout + CYCLE + SLACK
    assert all(_first(ev, "esc_timeout", after=6.0 - 0.1, esc=i) is not None for i in range(8))
    rearm = _first(ev, "gateway_armed", after=restart["t"])
    assert rearm is not None and res["status"]["gateway_rc"][0] == -9
    err = _pos_err(p)
    drift = err[(p["mono"] > kill_mono) & (p["mono"] < rearm["mono"])].max()
    final = _pos_err(p, 17.0).max()
    print(f"killed gateway: drift {drift:.3f} m while unpowered, {final:.4f} m in the last 3 s")
    assert final < 0.1 and final < drift
    # the killed gateway's recording: complete up to (at most one cycle before) the kill
    lines = (out / "gateway-1" / "cycles.jsonl").read_text().splitlines()
    cycles = []
    for x in lines:
        try:
            cycles.append(json.loads(x))
        except ValueError:  # a SIGKILL may cut the very last line
            assert x is lines[-1]
    last = max(c["now"] for c in cycles if c.get("k") is not None)
    assert kill_mono - 2 * CYCLE - SLACK <= last <= kill_mono
    assert len([c for c in cycles if c.get("k") is not None]) >= 0.9 * (last - cycles[0]["now"]) / CYCLE
    # the bench's records run through the kill without a gap
    assert np.max(np.diff(p["t"])) < 0.1 and p["t"][-1] >= 19.9


def test_bus_outage_is_survived(tmp_path, fmu_dir):
    """The bench's CAN port goes away for 1 s at t = 5 s: the ESCs stop (command timeout), the
    gateway loses their telemetry; when the bus comes back the same gateway process commands the
    thrusters again and the vehicle returns to station."""
    out = tmp_path / "outage"
    res = run(STATION, out=out, duration=15.0, faults=[{"kind": "bus_outage", "t": 5.0, "duration": 1.0}],
              cosim=False, report=False, fmu_dir=fmu_dir)
    ev = res["bench_events"]
    p, _ = _plant(out)
    m = _motors(p)
    assert not np.any(m[(p["t"] > 5.0 + 0.25 + 2 * CYCLE + SLACK) & (p["t"] < 6.0)])  # stopped in the outage
    back = _first(ev, "motors_running", after=6.0)
    assert back is not None and back["t"] < 6.0 + 2.0
    assert np.any(m[p["t"] > 8.0], axis=1).all()
    assert res["status"]["gateway_rc"] == [0]  # one gateway process from start to end
    err = _pos_err(p)
    final = _pos_err(p, 12.0).max()
    print(f"bus outage: control back {back['t'] - 6.0:.3f} s after the bus, max error {err.max():.4f} m, "
          f"{final:.4f} m in the last 3 s")
    assert final < 0.1
    assert np.max(np.diff(p["t"])) < 0.1  # nothing lost in the bench's records
    nows = [json.loads(x)["now"] for x in (out / "gateway-1" / "cycles.jsonl").read_text().splitlines()
            if x.strip() and json.loads(x).get("k") is not None]
    assert np.max(np.diff(nows)) < 0.2  # nor in the gateway's: it recorded every cycle through the outage


def test_lossy_delayed_corrupting_bus_still_holds_station(tmp_path, fmu_dir):
    """5 % frame loss both ways, 2 ms + up to 3 ms delay, 1 % corrupted frames for the whole run:
    the corrupted transfers are rejected (CRC / toggle) on both sides, nothing crashes and the
    vehicle holds station within 0.1 m."""
    out = tmp_path / "lossy"
    faults = [{"kind": "can_loss", "t": 0.0, "rate": 0.05}, {"kind": "can_delay", "t": 0.0, "delay": 0.002, "jitter": 0.003},
              {"kind": "can_corrupt", "t": 0.0, "rate": 0.01}]
    res = run(STATION, out=out, duration=12.0, faults=faults, cosim=False, report=False, fmu_dir=fmu_dir)
    s = json.loads((out / "bench" / "summary.json").read_text())
    assert s["rx_impairment"]["dropped"] > 0 and s["tx_impairment"]["corrupted"] > 0
    assert s["esc_rejected"] > 0  # the ESCs' reassembler threw away broken RawCommands
    assert res["status"]["gateway_rc"] == [0]
    p, _ = _plant(out)
    err = _pos_err(p)
    print(f"lossy bus: max position error {err.max():.4f} m, ESC side rejected {s['esc_rejected']} transfers")
    assert err.max() < 0.1
