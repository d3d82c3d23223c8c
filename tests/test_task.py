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


def test_forward_kinematics_accepts_any_geometry():
    tip = forward_kinematics(np.zeros(2), ArmSpec(link_lengths=(0.3, 0.1)))
    np.testing.assert_allclose(tip, [0.4, 0.0])
