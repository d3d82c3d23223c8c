"""Reference motions from CSV files: both layouts, the inverse kinematics, every rejection."""

from __future__ import annotations

import numpy as np
import pytest
from reference_csv import joint_motion, tip_motion, write_csv
from scara_task import (HOME_POSE, JOINT_NAMES, ArmSpec, ReferenceFileError,
                        continuous_inverse_kinematics, forward_kinematics, load_reference_file,
                        reference_motions)


def test_joint_file_gives_the_rows_after_the_start_as_the_reference(tmp_path):
    t, q = joint_motion()
    path = write_csv(tmp_path / "wave.csv", ("t", "joint1", "joint2"), t, q)
    loaded = load_reference_file(path)
    assert loaded.name == "wave" and loaded.space == "joint"
    assert loaded.sample_time == 0.01
    np.testing.assert_array_equal(loaded.positions, q[1:])


def test_joint_columns_are_matched_by_name_and_kinematic_names_work(tmp_path):
    t, q = joint_motion()
    swapped = load_reference_file(write_csv(tmp_path / "a.csv", ("t", "joint2", "joint1"),
                                            t, q[:, ::-1]))
    kinematic = load_reference_file(write_csv(tmp_path / "b.csv", ("t", "alpha", "beta"), t, q))
    np.testing.assert_array_equal(swapped.positions, q[1:])
    np.testing.assert_array_equal(kinematic.positions, q[1:])


def test_tip_file_inverse_kinematics_reproduces_the_tip_path(tmp_path):
    t, tip = tip_motion()
    loaded = load_reference_file(write_csv(tmp_path / "circle.csv", ("t", "x", "y"), t, tip))
    assert loaded.space == "tip" and loaded.positions.shape == (len(t) - 1, 2)
    np.testing.assert_allclose(forward_kinematics(loaded.positions), tip[1:], rtol=0, atol=1e-9)
    # the home pose's elbow branch, and a continuous joint path
    assert np.all(loaded.positions[:, 1] > 0.0)
    steps = np.abs(np.diff(np.vstack([HOME_POSE, loaded.positions]), axis=0))
    assert steps.max() < 0.01


def test_continuous_inverse_kinematics_stays_on_the_branch_it_starts_from():
    arm = ArmSpec()
    q_down = np.array([[0.3, -1.0], [0.32, -0.9], [0.35, -0.8]])
    tip = forward_kinematics(q_down, arm)
    np.testing.assert_allclose(continuous_inverse_kinematics(tip, arm, start=(0.3, -1.0)),
                               q_down, atol=1e-12)
    assert np.all(continuous_inverse_kinematics(tip, arm)[:, 1] > 0.0)  # from the home pose


def test_the_built_in_motions_pass_the_checks_every_file_must_pass(tmp_path):
    for name, q in reference_motions(0.01).items():
        t = np.arange(q.shape[0] + 1) * 0.01
        path = write_csv(tmp_path / f"{name}.csv", ("t", *JOINT_NAMES), t, np.vstack([HOME_POSE, q]))
        np.testing.assert_array_equal(load_reference_file(path).positions, q)


def _refused(path, line, *words):
    with pytest.raises(ReferenceFileError) as caught:
        load_reference_file(path)
    message = str(caught.value)
    assert "\n" not in message
    assert message.startswith(f"{path.name} line {line}: " if line else f"{path.name}: "), message
    for word in words:
        assert word in message, message
    assert caught.value.line == line
    return message


def _joint_file(tmp_path, q, t=None, name="m.csv", header=("t", "joint1", "joint2")):
    t = np.arange(len(q)) * 0.01 if t is None else t
    return write_csv(tmp_path / name, header, t, q)


def test_refuses_a_header_of_neither_layout(tmp_path):
    t, q = joint_motion()
    _refused(_joint_file(tmp_path, q, t, header=("time", "joint1", "joint2")), 1, "first column must be t")
    _refused(_joint_file(tmp_path, q, t, header=("t", "joint1", "elbow")), 1, "neither")


def test_refuses_a_row_with_missing_or_bad_values(tmp_path):
    t, q = joint_motion()
    path = _joint_file(tmp_path, q, t)
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:4] + ["0.03,0.1"] + lines[5:]) + "\n")
    _refused(path, 5, "2 values for the 3 columns")
    path.write_text("\n".join(lines[:6] + ["0.05,abc,1.0"] + lines[7:]) + "\n")
    _refused(path, 7, "not a number")
    path.write_text("\n".join(lines[:6] + ["0.05,nan,1.0"] + lines[7:]) + "\n")
    _refused(path, 7, "finite")


def test_refuses_too_few_samples(tmp_path):
    t, q = joint_motion()
    _refused(_joint_file(tmp_path, q[:5], t[:5]), None, "5 rows", "at least 10")


def test_refuses_uneven_sampling_naming_the_row(tmp_path):
    t, q = joint_motion()
    t = t.copy()
    t[20:] += 0.005
    _refused(_joint_file(tmp_path, q, t), 22, "uniform", "0.015")


def test_refuses_a_start_away_from_home_saying_by_how_much(tmp_path):
    t, q = joint_motion()
    _refused(_joint_file(tmp_path, q + [0.0, 0.05], t), 2, "joint2 starts +0.0500 rad from the home")
    t, tip = tip_motion()
    path = write_csv(tmp_path / "tip.csv", ("t", "x", "y"), t, tip + [0.003, 0.0])
    _refused(path, 2, "starts 3.000 mm from the home tip position")


def test_refuses_a_start_that_is_not_at_rest(tmp_path):
    t = np.arange(101) * 0.01
    q = np.asarray(HOME_POSE) + np.outer(t, [1.0, 0.0])  # 1 rad/s from the first sample
    _refused(_joint_file(tmp_path, q, t), 3, "not start at rest", "joint1 moves 0.01 rad in the "
             "first 0.01 s, from rest it moves at most 0.0025 rad")


def test_refuses_a_tip_out_of_reach(tmp_path):
    t, tip = tip_motion(radius=0.2)
    first = int(np.flatnonzero(np.linalg.norm(tip, axis=1) > 0.4)[0])
    _refused(write_csv(tmp_path / "far.csv", ("t", "x", "y"), t, tip), first + 2, "out of reach",
             "reaches [0.0500, 0.4000] m")


def test_refuses_joint_angles_inside_the_range_but_within_the_margin(tmp_path):
    t, q = joint_motion(duration=4.0, amplitude=(0.0, 0.85))  # beta peaks at 2.4208 rad
    arm = ArmSpec()
    assert q[:, 1].max() < arm.joint_upper[1] and q[:, 1].max() > arm.joint_upper[1] - arm.joint_margin
    first = int(np.flatnonzero(q[:, 1] > arm.joint_upper[1] - arm.joint_margin)[0])
    _refused(_joint_file(tmp_path, q, t), first + 2, "joint2 at", "margin of 0.05 rad")


def _first_above(q, order, limit):
    rate = np.abs(np.diff(q[:, 0], n=order)) / 0.01**order
    return int(np.flatnonzero(rate > limit)[0]) + order + 2


def test_refuses_joint_speeds_above_the_arm_limit(tmp_path):
    t, q = joint_motion(duration=0.6, amplitude=(2.0, 0.0))  # 2 rad in 0.3 s: 12.5 rad/s peak
    _refused(_joint_file(tmp_path, q, t), _first_above(q, 1, 7.9), "joint1 speed",
             "above the arm's limit 7.9 rad/s")


def test_refuses_joint_accelerations_above_the_arm_limit(tmp_path):
    t, q = joint_motion(duration=0.6, amplitude=(1.0, 0.0))  # about 64 rad/s^2 peak
    path = _joint_file(tmp_path, q, t)
    _refused(path, _first_above(q, 2, 50.0), "joint1 acceleration",
             "above the arm's limit 50 rad/s^2")
    assert load_reference_file(path, ArmSpec(acceleration_limits=(100.0, 200.0))).name == "m"
