"""Vehicle and arm presets (uvms_fmu.preset): the shipped files load with the published numbers, and
every kind of bad file is refused with a ConfigError naming the file, the field and the value.

Each bad file is a shipped preset's text, copied to tmp_path with exactly one change (the helper
asserts that the change applied once, so a later edit of a preset cannot make a test vacuous).
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from uvms_fmu.errors import ConfigError, UVMSError
from uvms_fmu.preset import (
    GRAVITY,
    PRESET_DIR,
    RHO_WATER,
    load_arm,
    load_uvms,
    load_vehicle,
)
from uvms_fmu.thrusters import allocation_matrix

VEHICLES = ("bluerov2_heavy", "bluerov2_heavy_wu2018")
ARMS = ("alpha5", "bravo7_like")


def _text(kind: str, name: str) -> str:
    return (PRESET_DIR / kind / f"{name}.toml").read_text()


def _write(tmp_path, text: str, name: str = "bad.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _edit(text: str, old: str, new: str, count: int = 1) -> str:
    """Replace the first `count` occurrences of `old` that start a line (so never inside a comment)
    by `new` (count=0: all of them); at least `count` (or one) must exist."""
    pattern = re.compile(r"^" + re.escape(old), re.M)
    n = len(pattern.findall(text))
    assert n >= max(count, 1), f"{old!r} starts {n} lines of the preset"
    return pattern.sub(lambda _: new, text, count=count)


def _assert_config_error(exc: pytest.ExceptionInfo, path, field: str, value: str) -> None:
    msg = str(exc.value)
    assert isinstance(exc.value, UVMSError) and isinstance(exc.value, ValueError)
    assert str(path) in msg, msg
    assert f"'{field}'" in msg, msg
    assert value in msg, msg
    assert exc.value.source == str(path)
    assert exc.value.field == field
    assert "\n" not in msg, "the CLI prints the message as one line"


# --------------------------------------------------------------------------- shipped presets
@pytest.mark.parametrize("name", VEHICLES)
def test_shipped_vehicle_loads(name):
    v = load_vehicle(name)
    assert v.source == str(PRESET_DIR / "vehicles" / f"{name}.toml")
    assert v.mass > 0 and v.volume > 0
    assert np.linalg.eigvalsh(v.inertia).min() > 0
    assert v.n_thrusters == 8
    assert [t.name for t in v.thrusters] == [f"T{i}" for i in range(1, 9)]
    for t in v.thrusters:
        assert np.linalg.norm(t.direction) == pytest.approx(1.0, abs=1e-12)
    assert np.linalg.matrix_rank(allocation_matrix(v)) == 6
    assert np.all(np.diff(v.curve_pwm) > 0) and np.all(np.diff(v.curve_force) >= 0)
    assert v.added_mass.shape == v.linear_damping.shape == v.quadratic_damping.shape == (6,)


@pytest.mark.parametrize("name", VEHICLES)
def test_shipped_vehicle_loads_by_path_too(name):
    path = PRESET_DIR / "vehicles" / f"{name}.toml"
    a, b = load_vehicle(path), load_vehicle(name)
    assert a.mass == b.mass and np.array_equal(a.inertia, b.inertia)


@pytest.mark.parametrize("name, n_joints", [("alpha5", 4), ("bravo7_like", 6)])
def test_shipped_arm_loads(name, n_joints):
    a = load_arm(name)
    assert a.source == str(PRESET_DIR / "arms" / f"{name}.toml")
    assert a.n_joints == n_joints
    assert a.joints[a.wrist_twist].name == "axis_b"
    assert a.home.shape == (n_joints,)
    for j, qh in zip(a.joints, a.home):
        assert j.lower <= qh <= j.upper
        assert np.linalg.norm(j.axis) == pytest.approx(1.0)
        assert np.linalg.eigvalsh(j.link.inertia).min() > 0
        assert j.link.mass > 0 and j.link.volume > 0


@pytest.mark.parametrize("name", ARMS)
def test_estimated_arm_bodies_are_labelled(name):
    """Neither arm has published inertial data: every body (base and links) says so."""
    a = load_arm(name)
    bodies = [a.base] + [j.link for j in a.joints]
    assert all(b.estimated for b in bodies), [b.name for b in bodies if not b.estimated]


def test_alpha5_numbers():
    a = load_arm("alpha5")
    assert [j.name for j in a.joints] == ["axis_e", "axis_d", "axis_c", "axis_b"]
    assert a.wrist_twist == 3
    assert [j.link.mass for j in a.joints] == [0.194, 0.429, 0.115, 0.333]
    assert a.base.mass == 0.341
    assert all(j.effort == 9.0 and j.velocity == 0.5 for j in a.joints)


def test_von_benzon_buoyancy_and_weight():
    """von Benzon 2022, Table A1: B = 131.6 N and W = 132.6 N (rho = 1000, g = 9.82)."""
    assert RHO_WATER == 1000.0 and GRAVITY == 9.82
    v = load_vehicle("bluerov2_heavy")
    B = RHO_WATER * GRAVITY * v.volume
    W = v.mass * GRAVITY
    assert B == pytest.approx(131.6, abs=0.1)
    assert W == pytest.approx(132.6, abs=0.1)
    assert W > B  # slightly negatively buoyant
    assert v.mass == 13.5
    assert np.array_equal(np.diag(v.inertia), [0.26, 0.23, 0.37])


def test_load_uvms_default_is_bluerov2_heavy_with_alpha5():
    p = load_uvms()
    assert p.vehicle.name.startswith("BlueROV2 Heavy (von Benzon")
    assert p.arm.name == "Reach Alpha 5"
    assert p.n == 10 and p.n_joints == 4
    assert p.payload_mass == 0.0
    assert p.with_payload(0.5).payload_mass == 0.5


@pytest.mark.parametrize("kind, name", [("vehicles", n) for n in VEHICLES] + [("arms", n) for n in ARMS])
def test_unmodified_copy_loads(tmp_path, kind, name):
    """The baseline of the bad-file tests: the copied text itself is fine."""
    p = _write(tmp_path, _text(kind, name))
    loaded = (load_vehicle if kind == "vehicles" else load_arm)(p)
    assert loaded.source == str(p)


# --------------------------------------------------------------------------- bad vehicle files
_ALL_DOWN = "direction = [0.0, 0.0, -1.0]"

BAD_VEHICLES = {
    # id: (old, new, count, field, offending value as it appears in the message)
    "negative_mass": ("mass = 13.5", "mass = -13.5", 1, "vehicle.mass", "-13.5"),
    "zero_mass": ("mass = 13.5", "mass = 0.0", 1, "vehicle.mass", "0.0"),
    "zero_volume": ("volume = 0.0134", "volume = 0", 1, "vehicle.volume", "got 0"),
    "inertia_negative_moment": ("inertia = [0.26, 0.23, 0.37]", "inertia = [0.26, -0.1, 0.37]", 1,
                                "vehicle.inertia", "-0.1"),
    "inertia_3x3_negative_eigenvalue": (
        "inertia = [0.26, 0.23, 0.37]",
        "inertia = [[0.26, 0.3, 0.0], [0.3, 0.23, 0.0], [0.0, 0.0, 0.37]]", 1,
        "vehicle.inertia", "0.3"),
    "inertia_3x3_asymmetric": (
        "inertia = [0.26, 0.23, 0.37]",
        "inertia = [[0.26, 0.05, 0.0], [0.0, 0.23, 0.0], [0.0, 0.0, 0.37]]", 1,
        "vehicle.inertia", "0.05"),
    "inertia_2x2": ("inertia = [0.26, 0.23, 0.37]", "inertia = [[0.26, 0.0], [0.0, 0.23]]", 1,
                    "vehicle.inertia", "[[0.26, 0.0], [0.0, 0.23]]"),
    "unknown_key_masss": ("mass = 13.5", "mass = 13.5\nmasss = 13.5", 1, "vehicle.masss", "'masss'"),
    "unknown_key_in_thruster_unit": ('name = "T1"', 'name = "T1"\ncolour = "red"', 1,
                                     "thrusters.unit[0].colour", "'colour'"),
    "unknown_top_level_table": ("[vehicle]", "[hull]\ncolour = 1\n\n[vehicle]", 1, "hull", "'hull'"),
    "thruster_count_7_with_8_units": ("count = 8", "count = 7", 1, "thrusters.count", "7"),
    "thruster_count_not_integer": ("count = 8", "count = 8.5", 1, "thrusters.count", "8.5"),
    "non_unit_direction": ("direction = [0.0, 0.0, -1.0]", "direction = [0.0, 0.0, -0.9]", 1,
                           "thrusters.unit[4].direction", "-0.9"),
    "rank_deficient_geometry": (None, None, 0, "thrusters.unit", "rank 3"),
    "curve_force_not_monotone": ("curve_force = [-39.9, -14.1, -4.7, 0.0, 0.0, 5.9, 17.8, 51.5]",
                                 "curve_force = [-39.9, -14.1, -4.7, 0.0, 0.0, 5.9, 3.0, 51.5]", 1,
                                 "thrusters.curve_force", "3.0"),
    "curve_force_wrong_length": ("curve_force = [-39.9, -14.1, -4.7, 0.0, 0.0, 5.9, 17.8, 51.5]",
                                 "curve_force = [-39.9, -14.1, -4.7, 0.0, 0.0, 5.9, 51.5]", 1,
                                 "thrusters.curve_force", "[-39.9, -14.1, -4.7, 0.0, 0.0, 5.9, 51.5]"),
    "curve_pwm_not_increasing": ("curve_pwm = [1100.0, 1300.0, 1400.0,",
                                 "curve_pwm = [1100.0, 1400.0, 1300.0,", 1,
                                 "thrusters.curve_pwm", "1300.0"),
    "missing_required_field": ("volume = 0.0134 ", "", 1, "vehicle.volume", "None"),
    "missing_thruster_name": ('name = "T8"\n', "", 1, "thrusters.unit[7].name", "None"),
    "wrong_length_r_g": ("r_g = [0.0, 0.0, 0.0]", "r_g = [0.0, 0.0]", 1, "vehicle.r_g", "[0.0, 0.0]"),
    "wrong_length_added_mass": ("added_mass = [6.36, 7.12, 18.68, 0.189, 0.135, 0.222]",
                                "added_mass = [6.36, 7.12, 18.68, 0.189, 0.135]", 1,
                                "vehicle.added_mass", "[6.36, 7.12, 18.68, 0.189, 0.135]"),
    "wrong_length_thruster_position": ("position = [0.156, 0.111, 0.085]", "position = [0.156, 0.111]", 1,
                                       "thrusters.unit[0].position", "[0.156, 0.111]"),
    "negative_damping": ("linear_damping = [13.7,", "linear_damping = [-13.7,", 1,
                         "vehicle.linear_damping", "-13.7"),
    "string_for_number": ("lag = 0.1 ", 'lag = "fast" ', 1, "thrusters.lag", "'fast'"),
}


@pytest.mark.parametrize("case", list(BAD_VEHICLES), ids=list(BAD_VEHICLES))
def test_bad_vehicle_file_is_refused(tmp_path, case):
    old, new, count, field, value = BAD_VEHICLES[case]
    text = _text("vehicles", "bluerov2_heavy")
    if case == "rank_deficient_geometry":
        # all eight thrusters point the same way: forces along z and moments about x, y only
        text = re.sub(r"^direction = .*$", _ALL_DOWN, text, flags=re.M)
        assert text.count(_ALL_DOWN) == 8
    else:
        text = _edit(text, old, new, count)
    p = _write(tmp_path, text)
    with pytest.raises(ConfigError) as exc:
        load_vehicle(p)
    _assert_config_error(exc, p, field, value)


def test_toml_syntax_error_names_file_and_line(tmp_path):
    text = _text("vehicles", "bluerov2_heavy")
    lines = text.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith("mass = 13.5"))
    lines[i] = "mass = = 13.5"
    p = _write(tmp_path, "\n".join(lines) + "\n")
    with pytest.raises(ConfigError) as exc:
        load_vehicle(p)
    # the offending value of a syntax error is the parser's message, which locates it
    _assert_config_error(exc, p, "<syntax>", f"line {i + 1}")


def test_missing_file(tmp_path):
    p = tmp_path / "nope.toml"
    with pytest.raises(ConfigError) as exc:
        load_vehicle(p)
    _assert_config_error(exc, p, "<file>", "no such file")


# --------------------------------------------------------------------------- bad arm files
BAD_ARMS = {
    "home_above_upper_limit": ("home = [3.1, 0.7, 0.4, 2.1]", "home = [3.1, 0.7, 0.4, 7.0]", 1,
                               "arm.home[3]", "7.0"),
    "home_below_lower_limit": ("home = [3.1, 0.7, 0.4, 2.1]", "home = [3.1, -0.5, 0.4, 2.1]", 1,
                               "arm.home[1]", "-0.5"),
    "home_wrong_length": ("home = [3.1, 0.7, 0.4, 2.1]", "home = [3.1, 0.7, 0.4]", 1,
                          "arm.home", "[3.1, 0.7, 0.4]"),
    "prismatic_joint": ('type = "revolute"', 'type = "prismatic"', 1, "arm.joint[0].type", "'prismatic'"),
    "wrist_twist_not_a_joint": ('wrist_twist = "axis_b"', 'wrist_twist = "axis_z"', 1,
                                "arm.wrist_twist", "'axis_z'"),
    "negative_link_mass": ("mass = 0.194", "mass = -0.194", 1, "arm.joint[0].link.mass", "-0.194"),
    "zero_base_mass": ("mass = 0.341", "mass = 0.0", 1, "arm.base.mass", "0.0"),
    "link_inertia_not_positive_definite": (
        'name = "link_e"', 'name = "link_e"\ninertia = [0.001, -0.001, 0.001]', 1,
        "arm.joint[0].link.inertia", "-0.001"),
    "unknown_key_in_joint": ('name = "axis_d"', 'name = "axis_d"\ngear = 3', 1, "arm.joint[1].gear", "'gear'"),
    "non_unit_joint_axis": ("axis = [0.0, 1.0, 0.0]", "axis = [0.0, 2.0, 0.0]", 1,
                            "arm.joint[1].axis", "2.0"),
    "upper_not_above_lower": ("upper = 3.8", "upper = -1.0", 1, "arm.joint[1].upper", "-1.0"),
    "wrong_length_xyz": ("xyz = [-0.02, 0.0, 0.033]", "xyz = [-0.02, 0.0, 0.033, 1.0]", 1,
                         "arm.joint[1].xyz", "[-0.02, 0.0, 0.033, 1.0]"),
    "missing_effort": ("effort = 9.0\n", "", 1, "arm.joint[0].effort", "None"),
    "bad_segment": ("segment = [[0.0, 0.0, 0.0], [-0.02, 0.0, 0.033]]", "segment = [[0.0, 0.0, 0.0]]", 1,
                    "arm.joint[0].link.segment", "[[0.0, 0.0, 0.0]]"),
    "degenerate_segment": ("segment = [[0.0, 0.0, 0.0], [-0.02, 0.0, 0.033]]",
                           "segment = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]", 1,
                           "arm.joint[0].link.segment", "[[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]"),
    "estimated_not_bool": ("drag_cd = 1.2\nestimated = true", 'drag_cd = 1.2\nestimated = "yes"', 1, "arm.base.estimated", "'yes'"),
}


@pytest.mark.parametrize("case", list(BAD_ARMS), ids=list(BAD_ARMS))
def test_bad_arm_file_is_refused(tmp_path, case):
    old, new, count, field, value = BAD_ARMS[case]
    p = _write(tmp_path, _edit(_text("arms", "alpha5"), old, new, count))
    with pytest.raises(ConfigError) as exc:
        load_arm(p)
    _assert_config_error(exc, p, field, value)


def test_duplicate_joint_names_are_refused(tmp_path):
    p = _write(tmp_path, _edit(_text("arms", "alpha5"), 'name = "axis_d"', 'name = "axis_e"'))
    with pytest.raises(ConfigError) as exc:
        load_arm(p)
    _assert_config_error(exc, p, "arm.joint.name", "'axis_e', 'axis_e'")


def test_bravo7_home_outside_limits(tmp_path):
    p = _write(tmp_path, _edit(_text("arms", "bravo7_like"), "home = [0.0, 1.2, 2.0, 0.0, 1.2, 0.0]",
                               "home = [0.0, 1.2, 2.0, 0.0, 1.2, 6.5]"))
    with pytest.raises(ConfigError) as exc:
        load_arm(p)
    _assert_config_error(exc, p, "arm.home[5]", "6.5")


# --------------------------------------------------------------------------- names
@pytest.mark.parametrize("loader, kind, known", [(load_vehicle, "vehicles", VEHICLES), (load_arm, "arms", ARMS)])
def test_unknown_preset_name_lists_the_known_ones(loader, kind, known):
    with pytest.raises(ConfigError) as exc:
        loader("no_such_preset")
    msg = str(exc.value)
    assert "no_such_preset" in msg and "'<preset>'" in msg
    for k in known:
        assert f"'{k}'" in msg, msg


def test_load_uvms_with_unknown_arm():
    with pytest.raises(ConfigError, match="alpha5"):
        load_uvms("bluerov2_heavy", "gripper9000")
