"""The task package: arm facts, reference checks and the needle-tip error, without the simulator."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from scara_task import (HOME_POSE, ArmSpec, check_reference, forward_kinematics,
                        reference_motions, tip_distance_mm, tip_error_mm)

ROOT = Path(__file__).resolve().parents[1]


def test_task_package_imports_without_the_simulator_or_ros():
    """A real arm's controller has scara_task but neither sim_scara nor (for this) rclpy."""
    code = ("import sys\n"
            "class Block:\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name.split('.')[0] in ('sim_scara', 'rclpy'):\n"
            "            raise ImportError(f'blocked: {name}')\n"
            "sys.meta_path.insert(0, Block())\n"
            "import scara_task\n"
            "print(sorted(scara_task.reference_motions(0.01)))\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT / "scara_task"))
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    assert "reach_and_inject" in done.stdout


def test_simulator_shares_the_task_geometry_and_limits():
    from sim_scara import ScaraParams

    task, sim = ArmSpec(), ScaraParams()
    for name in ("link_lengths", "torque_limits", "joint_lower", "joint_upper"):
        assert getattr(sim, name) == getattr(task, name), name


def test_arm_spec_rejects_impossible_values():
    with pytest.raises(ValueError, match="link_lengths"):
        ArmSpec(link_lengths=(0.2, -0.1))
    with pytest.raises(ValueError, match="joint_lower"):
        ArmSpec(joint_lower=(1.0, 0.0), joint_upper=(0.5, 1.0))


def test_tip_error_of_a_known_displacement():
    """Link 2 of 0.175 m turned by 0.01 rad moves the tip by the chord 2 l sin(0.005)."""
    reference = np.tile(HOME_POSE, (4, 1))
    measured = reference + [0.0, 0.01]
    chord_mm = 1e3 * 2 * 0.175 * math.sin(0.005)
    np.testing.assert_allclose(tip_distance_mm(reference, measured), chord_mm, rtol=1e-12)
    rms, peak = tip_error_mm(reference, measured)
    assert rms == pytest.approx(chord_mm) and peak == pytest.approx(chord_mm)
    longer = ArmSpec(link_lengths=(0.225, 0.35))
    assert tip_error_mm(reference, measured, longer)[1] == pytest.approx(2 * chord_mm)
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        tip_distance_mm(reference, measured[:3])


def test_reference_motions_are_within_the_joint_range_and_checked():
    for name, motion in reference_motions(0.01).items():
        np.testing.assert_array_equal(check_reference(motion, name=name), motion)
    outside = reference_motions(0.01)["workspace_sweep"].copy()
    outside[7, 1] = 3.0
    with pytest.raises(ValueError, match="joint 2 at sample 7"):
        check_reference(outside, name="sweep")
    with pytest.raises(ValueError, match="finite"):
        check_reference(np.full((3, 2), np.nan))


@pytest.mark.parametrize("sample_time", [0.01, 0.002, 0.001])
@pytest.mark.parametrize("duration", [0.5, 0.7, 1.0, 1.5, 2.0, 2.9, 3.0, 4.5, 6.0])
def test_the_built_in_motions_are_within_the_speed_and_acceleration_limits_at_every_duration(
        duration, sample_time):
    arm = ArmSpec()
    for name, motion in reference_motions(sample_time, duration).items():
        path = np.vstack([HOME_POSE, motion])
        speed = np.abs(np.diff(path, axis=0)).max(axis=0) / sample_time
        acceleration = np.abs(np.diff(path, 2, axis=0)).max(axis=0) / sample_time**2
        assert np.all(speed <= arm.speed_limits) and np.all(acceleration <= arm.acceleration_limits), \
            (name, speed, acceleration)
        np.testing.assert_array_equal(check_reference(motion, arm, name, sample_time), motion)


def test_short_trials_cover_the_square_of_their_share_of_the_default_duration():
    full = reference_motions(0.01)
    short = reference_motions(0.01, 1.5)  # (1.5 / 3)^2 = 1/4 of every distance
    sweep = full["workspace_sweep"][1::2] - HOME_POSE  # the same phases of the trial
    np.testing.assert_allclose(short["workspace_sweep"] - HOME_POSE, sweep / 4.0, atol=1e-12)
    home_tip = forward_kinematics(np.asarray(HOME_POSE))
    reach = np.linalg.norm(forward_kinematics(full["reach_and_inject"]) - home_tip, axis=1).max()
    shorter = np.linalg.norm(forward_kinematics(short["reach_and_inject"]) - home_tip, axis=1).max()
    assert shorter == pytest.approx(reach / 4.0, rel=1e-3)


def test_a_reference_too_fast_for_the_arm_is_refused_with_the_sample_and_the_limit():
    sweep = reference_motions(0.01)["workspace_sweep"]
    arm = ArmSpec()
    np.testing.assert_array_equal(check_reference(sweep, arm, "sweep", 0.01), sweep)
    # the 3 s sweep played in 0.6 s: five times the speed, 25 times the acceleration
    with pytest.raises(ValueError, match=r"sweep at sample \d+: joint 2 speed [\d.]+ rad/s is "
                       r"above the arm's limit 12.6 rad/s"):
        check_reference(sweep, arm, "sweep", 0.002)
    with pytest.raises(ValueError, match=r"sweep at sample \d+: joint 1 acceleration [\d.]+ "
                       r"rad/s\^2 is above the arm's limit 50 rad/s\^2"):
        check_reference(sweep, ArmSpec(speed_limits=(100.0, 100.0)), "sweep", 0.002)
    with pytest.raises(ValueError, match=r"sweep at sample \d+: joint 1 speed [\d.]+ rad/s is "
                       r"above the arm's limit 2 rad/s"):
        check_reference(sweep, ArmSpec(speed_limits=(2.0, 12.6)), "sweep", 0.01)
    with pytest.raises(ValueError, match=r"sweep at sample 0: the path does not start at rest: "
                       r"joint 2 moves 0.0199\d rad in the first 0.01 s, from rest it moves at "
                       r"most 0.01 rad"):
        check_reference(sweep + [0.0, 0.02], arm, "sweep", 0.01)
    # without a sample time only the joint range is checked (the learner's own inputs, say)
    np.testing.assert_array_equal(check_reference(sweep + [0.0, 0.01], arm, "sweep"), sweep + [0.0, 0.01])


def test_forward_kinematics_accepts_any_geometry():
    tip = forward_kinematics(np.zeros(2), ArmSpec(link_lengths=(0.3, 0.1)))
    np.testing.assert_allclose(tip, [0.4, 0.0])
