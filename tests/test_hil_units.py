"""The HIL bench's pure parts, without a bus or a clock: fault schedule and impairments, ESC nodes,
autopilot / arm / ground-station messages, the generated gateway configuration, config errors."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from gateway import dronecan as dc
from gateway import mavlink as gm
from gateway.attitude import euler_from_quaternion
from gateway.config import parse_config
from hil.autopilot import ArmController, Autopilot, GroundStation, local_position_fields, odometry_fields
from hil.cli import parse_fault as cli_fault
from hil.config import ArmConfig, AutopilotConfig, GcsConfig, load_bench_config, parse_bench_config
from hil.esc_node import EscBank, EscNode
from hil.faults import FROM_GATEWAY, TO_GATEWAY, CanImpairment, Fault, FaultSchedule
from hil.gwconfig import gateway_config, to_toml
from uvms_fmu.errors import ConfigError, UVMSError
from uvms_fmu.kinematics import rot_rpy
from uvms_fmu.scenario import load_scenario

BENCH = "hil/bench_udp.toml"



def _bench_data(**extra):
    data = tomllib.loads(open(BENCH).read())
    for k, v in extra.items():
        data[k] = v
    return data


# --------------------------------------------------------------------------- configuration
def test_shipped_bench_configs_load():
    for name in ("hil/bench_udp.toml", "hil/bench_vcan.toml"):
        cfg = load_bench_config(name)
        assert len(cfg.esc.node_ids) == 8 and cfg.esc.reverse[1] and cfg.esc.reverse[6]
    assert load_bench_config("hil/bench_vcan.toml").can.bus_kwargs() == {"interface": "socketcan",
                                                                         "channel": "vcan0", "bitrate": 1_000_000}
    assert "bitrate" not in load_bench_config(BENCH).can.bus_kwargs()  # udp_multicast has none


@pytest.mark.parametrize("section, key, value, field", [
    ("esc", "node_ids", [20, 20, 22], "esc.node_ids"),
    ("esc", "reverse", [True], "esc.reverse"),
    ("esc", "command_timeout", -1.0, "esc.command_timeout"),
    ("autopilot", "system_id", 300, "autopilot.system_id"),
    ("bench", "surprise", 1, "bench.surprise"),
])
def test_bench_config_errors_name_the_field(section, key, value, field):
    data = _bench_data()
    data[section][key] = value
    with pytest.raises(ConfigError) as ei:
        parse_bench_config(data, "bench.toml")
    assert ei.value.field == field and ei.value.source == "bench.toml"


@pytest.mark.parametrize("fault, field", [
    ({"kind": "meteor", "t": 1.0}, "fault[0].kind"),
    ({"kind": "can_loss", "t": 1.0, "rate": 1.5}, "fault[0].rate"),
    ({"kind": "esc_dead", "t": 1.0, "esc": 8}, "fault[0].esc"),
    ({"kind": "sensor_drop", "t": 1.0, "stream": "GPS"}, "fault[0].stream"),
    ({"kind": "gateway_kill", "t": 1.0, "duration": 2.0}, "fault[0].duration"),
    ({"kind": "bus_outage", "t": -1.0, "duration": 2.0}, "fault[0].t"),
])
def test_fault_errors_name_the_field(fault, field):
    with pytest.raises(ConfigError) as ei:
        parse_bench_config(_bench_data(fault=[fault]), "bench.toml")
    assert ei.value.field == field


def test_cli_fault_syntax():
    assert cli_fault("esc_dead:5:esc=2") == {"kind": "esc_dead", "t": 5.0, "esc": 2}
    assert cli_fault("sensor_drop:3.5:stream=ATTITUDE,duration=2") == \
        {"kind": "sensor_drop", "t": 3.5, "stream": "ATTITUDE", "duration": 2}
    with pytest.raises(UVMSError, match="'t'"):
        cli_fault("esc_dead:soon")


# --------------------------------------------------------------------------- faults
def test_schedule_windows():
    s = FaultSchedule([Fault("esc_dead", 2.0, esc=3), Fault("bus_outage", 5.0, 1.0),
                       Fault("sensor_freeze", 1.0, 2.0, stream="ATTITUDE")])
    assert s.esc_state(1.99, 3) == "ok" and s.esc_state(2.0, 3) == "esc_dead" and s.esc_state(99, 3) == "esc_dead"
    assert s.esc_state(3.0, 2) == "ok"
    assert not s.bus_out(4.99) and s.bus_out(5.5) and not s.bus_out(6.0)
    assert s.stream_state(2.5, "ATTITUDE").kind == "sensor_freeze" and s.stream_state(3.0, "ATTITUDE") is None


def test_impairment_loss_rate_is_seeded_and_close_to_the_rate():
    def dropped(seed):
        imp = CanImpairment(FaultSchedule([Fault("can_loss", 0.0, rate=0.2)]), TO_GATEWAY, seed)
        for i in range(5000):
            imp.offer(1.0, 0.0, (i, b"\x01"))
        return [f[0] for f in imp.due(0.0)], imp.stats["dropped"]

    kept, n = dropped(1)
    assert kept == dropped(1)[0]  # seeded: the same frames
    assert n + len(kept) == 5000 and abs(n / 5000 - 0.2) < 0.02


def test_impairment_delay_keeps_order_and_direction():
    s = FaultSchedule([Fault("can_delay", 0.0, delay=0.01, jitter=0.02, direction=FROM_GATEWAY)])
    imp = CanImpairment(s, FROM_GATEWAY, seed=3)
    for i in range(200):
        imp.offer(1.0, i * 1e-3, (i, b""))
    assert imp.due(0.0105) == [] or imp.due(0.0105)[0][0] == 0
    out = imp.due(10.0)
    assert [f[0] for f in out] == list(range(len(out)))  # FIFO, even with jitter
    other = CanImpairment(s, TO_GATEWAY, seed=3)
    other.offer(1.0, 0.0, (1, b"\x00"))
    assert other.due(0.0) == [(1, b"\x00")]  # the other direction is not delayed


def test_corruption_flips_one_bit_and_the_reassembler_rejects_it():
    frames = dc.encode_esc_status(dc.EscStatus(0, 16.0, 1.0, 300.0, 1000, 10, 2), source_node_id=22, transfer_id=0)
    imp = CanImpairment(FaultSchedule([Fault("can_corrupt", 0.0, rate=1.0)]), TO_GATEWAY, seed=5)
    for f in frames:
        imp.offer(0.5, 0.0, f)
    bad = imp.due(0.0)
    for (i0, d0), (i1, d1) in zip(frames, bad):
        assert i0 == i1 and bin(int.from_bytes(d0, "big") ^ int.from_bytes(d1, "big")).count("1") == 1
    r = dc.Reassembler()
    outs = [r.feed(i, d, 0.0) for i, d in bad]
    assert not any(isinstance(o, dc.Transfer) for o in outs)


def test_outage_drops_everything():
    imp = CanImpairment(FaultSchedule([Fault("bus_outage", 1.0, 1.0)]), TO_GATEWAY)
    imp.offer(1.5, 0.0, (1, b""))
    imp.offer(2.5, 0.0, (2, b""))
    assert imp.due(1.0) == [(2, b"")] and imp.stats["outage"] == 1


# --------------------------------------------------------------------------- ESC nodes
def test_esc_node_follows_raw_command_with_wiring_and_times_out():
    n = EscNode(1, 21, reverse=True, command_timeout=0.25)
    bank = EscBank([n])
    for can_id, data in dc.encode_raw_command([0, 4095, 0], source_node_id=10, transfer_id=0):
        bank.feed(can_id, data, 1.0)
    assert bank.raw_commands == 1 and n.raw == 4095
    assert n.motor_command(1.1) == pytest.approx(-4095 / 8191)  # reversed wiring
    assert n.motor_command(1.2499) != 0.0
    assert n.motor_command(1.2501) == 0.0 and n.timed_out
    assert n.motor_command(1.1, "esc_dead") == 0.0 and n.plant_failed("esc_stalled")


def test_esc_status_is_decoded_by_the_dronecan_package():
    import dronecan

    n = EscNode(4, 24, status_hz=10, node_status_hz=1)
    n.on_raw_command((0, 0, 0, 0, 8191), 0.0)
    frames = n.frames_due(1.0, thrust=51.5)
    status = [f for f in frames if dc.parse_can_id(f[0]).data_type_id == dc.ESC_STATUS_ID]
    tr = dronecan.transport.Transfer()
    tr.from_frames([dronecan.transport.Frame(i, bytearray(d), True) for i, d in status])
    msg = tr.payload
    assert tr.source_node_id == 24 and msg.esc_index == 4
    assert msg.rpm == 3500 and msg.voltage == pytest.approx(16.0) and msg.power_rating_pct == 100
    assert msg.current == pytest.approx(24.0, rel=1e-3)
    assert n.frames_due(1.0, 0.0) == []  # nothing more due at the same time
    assert n.frames_due(5.0, 0.0, "esc_silent") == [] and n.frames_due(9.0, 0.0, "esc_dead") == []


def test_stalled_esc_reports_zero_rpm_and_counts_errors():
    n = EscNode(0, 20)
    n.on_raw_command((4000,), 0.0)
    s1, s2 = n.status(30.0, "esc_stalled"), n.status(30.0, "esc_stalled")
    assert s1.rpm == 0 and s2.error_count == s1.error_count + 1


# --------------------------------------------------------------------------- MAVLink emulation
def test_sensor_fields_match_the_plant_state():
    eta = np.array([1.0, -2.0, 0.5, 0.1, -0.2, 2.5])
    nu = np.array([0.3, -0.1, 0.05, 0.01, 0.02, -0.03])
    o = odometry_fields(eta, nu)
    assert euler_from_quaternion(o["q"]) == pytest.approx(tuple(eta[3:]), abs=1e-12)
    assert (o["vx"], o["vy"], o["vz"]) == tuple(nu[:3])  # body frame (child frame BODY_FRD)
    lp = local_position_fields(eta, nu)
    assert [lp["vx"], lp["vy"], lp["vz"]] == pytest.approx(rot_rpy(eta[3:]) @ nu[:3])


def test_autopilot_rates_latency_drop_and_freeze(dialect):
    cfg = AutopilotConfig(attitude_hz=50, local_position_hz=0, odometry_hz=0, heartbeat_hz=0, latency=0.02)
    s = FaultSchedule([Fault("sensor_freeze", 1.0, 1.0, stream="ATTITUDE"),
                       Fault("sensor_drop", 3.0, 1.0, stream="ATTITUDE")])
    ap = Autopilot(dialect, cfg, s)
    sent = []
    for k in range(1000):  # 5 s at 200 Hz
        tb = k * 0.005
        ap.tick(tb, tb, tb, [0, 0, 0, 0, 0, tb], np.zeros(6))
        sent += [(tb, m) for m in ap.due(tb)]
    times = [tb for tb, _ in sent]
    yaws = [m.yaw for _, m in sent]
    assert abs(len(sent) - 50 * 4) <= 3  # 50 Hz for 5 s, minus the 1 s drop
    lat = [tb - m.time_boot_ms / 1000 for tb, m in sent]
    assert min(lat) >= 0.02 - 1e-9 and max(lat) <= 0.02 + 0.005 + 1e-3  # latency, plus the tick
    frozen = [y for tb, y in zip(times, yaws) if 1.03 <= tb < 2.0]
    assert len(set(frozen)) == 1 and frozen[0] < 1.0  # values of the freeze's start
    assert not [tb for tb in times if 3.03 <= tb < 4.0]  # dropped
    assert max(yaws) > 4.9  # live again


def test_arm_controller_takes_torque_commands_only(dialect):
    arm = ArmController(dialect, ArmConfig(system_id=1, component_id=154), FaultSchedule([]), 4)
    mav = gm.new_mavlink(dialect, 1, 191)

    def roundtrip(msg):
        return gm.parse(gm.new_mavlink(dialect, 9, 9), gm.pack(mav, msg))[0]

    arm.on_message(roundtrip(gm.joint_command_message(dialect, 0, 1, 154, gm.MODE_TORQUE, [1, 2, 3, 4])), 10.0)
    arm.on_message(roundtrip(gm.joint_command_message(dialect, 0, 1, 154, gm.MODE_POSITION, [9, 9, 9, 9])), 10.0)
    arm.on_message(roundtrip(gm.joint_command_message(dialect, 0, 1, 77, gm.MODE_TORQUE, [7, 7, 7, 7])), 10.0)
    assert arm.commands == 1 and arm.rejected == 1
    assert arm.torque(10.1).tolist() == [1, 2, 3, 4] and arm.torque(10.3).tolist() == [0, 0, 0, 0]
    js = arm.tick(0.0, 0.0, [0.1, 0.2, 0.3, 0.4], [0, 0, 0, 0], [1, 2, 3, 4])
    st = gm.read_joint_state(roundtrip(js))
    assert st.position == pytest.approx((0.1, 0.2, 0.3, 0.4)) and st.effort == (1, 2, 3, 4)


def test_ground_station_arms_until_armed_and_rearms(dialect):
    g = GroundStation(dialect, GcsConfig(arm_retry=0.5))
    assert not [m for m in g.tick(0.0) if m.get_type() == "COMMAND_LONG"]  # gateway not seen yet
    gw = gm.new_mavlink(dialect, 1, 191)

    def hb(armed):
        m = dialect.MAVLink_heartbeat_message(12, 0, 128 if armed else 0, 0, 4, 3)
        return gm.parse(gm.new_mavlink(dialect, 9, 9), gm.pack(gw, m))[0]

    g.on_message(hb(False), 0.1)
    arms = [m for m in g.tick(0.2) if m.get_type() == "COMMAND_LONG"]
    assert len(arms) == 1 and arms[0].command == 400 and arms[0].param1 == 1 and arms[0].target_component == 191
    assert not [m for m in g.tick(0.3) if m.get_type() == "COMMAND_LONG"]  # retry period
    assert g.on_message(hb(True), 0.4) == "armed"
    assert not [m for m in g.tick(2.0) if m.get_type() == "COMMAND_LONG"]
    assert g.on_message(hb(False), 2.1) == "disarmed"
    assert [m for m in g.tick(2.2) if m.get_type() == "COMMAND_LONG"]  # rearm


# --------------------------------------------------------------------------- gateway configuration
@pytest.mark.parametrize("scenario", ["hil/station_keeping.toml", "exp2_end_effector"])
def test_generated_gateway_config_is_valid(scenario):
    from uvms_fmu.cosim import scenario_parameters

    sc = load_scenario(scenario)
    bench = load_bench_config(BENCH)
    text = to_toml(gateway_config(sc, "dob", bench, port=14550), header="test")
    cfg = parse_config(tomllib.loads(text), "gen.toml")
    params = scenario_parameters(sc, "dob")["UVMSController"]
    assert cfg.fmu.parameters == {k: v for k, v in params.items()}  # every parameter, bit for bit
    assert [o.reverse for o in cfg.outputs] == list(bench.esc.reverse)
    srcs = {i.fmu: i.source for i in cfg.inputs}
    assert srcs["nu[1]"] == "ODOMETRY.vx" and srcs["eta[6]"] == "ATTITUDE.yaw" and srcs["qdot[4]"] == \
        "JOINT_STATE.velocity[3]"
    assert cfg.joint_command.target_component == bench.arm.component_id
    if sc.goal is None:
        assert cfg.planner is None and cfg.fmu.inputs["xi_d[7]"] == sc.q0[0]
    else:
        assert cfg.planner.mode == "end_effector" and cfg.planner.duration == sc.goal.T


def test_trajectory_scenarios_are_refused():
    with pytest.raises(UVMSError, match="segments"):
        gateway_config(load_scenario("exp1_heading"), "dob", load_bench_config(BENCH), 14550)


def test_toml_writer_round_trips():
    d = {"a": 1, "b": {"x.y[1]": 0.1 + 0.2, "flag": True, "s": 'q"uote'}, "arr": [{"k": [1, 2]}, {"k": []}]}
    assert tomllib.loads(to_toml(d)) == d
    with pytest.raises(ValueError, match="finite"):
        to_toml({"x": math.nan})
