"""Motion files on the command line: the trial manager's checks before anything starts, and the
copies the run folder keeps (no nodes)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from reference_csv import joint_motion, tip_motion, write_csv
from ros_harness import PARAMETER_FILE

from aimole_ros.motion_files import (check_motions, file_sample_time, keep_motion_files,
                                     trial_manager_values)


def test_files_and_built_in_motions_become_the_trial_managers_references(tmp_path):
    t, q = joint_motion()
    wave = write_csv(tmp_path / "wave.csv", ("t", "joint1", "joint2"), t, q)
    references = check_motions(["reach_and_inject", str(wave)], PARAMETER_FILE)
    assert [ref.name for ref in references] == ["reach_and_inject", "wave"]
    np.testing.assert_array_equal(references[1].positions, q[1:])


def test_a_file_at_another_sample_time_than_the_rig_is_refused(tmp_path):
    t, q = joint_motion(sample_time=0.02)
    slow = write_csv(tmp_path / "slow.csv", ("t", "joint1", "joint2"), t, q)
    with pytest.raises(ValueError, match=r"slow.csv: sample time 0.02 s, the trial manager runs "
                                         r"at 0.01 s"):
        check_motions([str(slow)], PARAMETER_FILE)
    assert file_sample_time([slow], PARAMETER_FILE) == 0.02  # what the CLI then runs at
    assert check_motions([str(slow)], PARAMETER_FILE, sample_time=0.02)[0].sample_time == 0.02
    t, tip = tip_motion()
    fast = write_csv(tmp_path / "fast.csv", ("t", "x", "y"), t, tip)
    with pytest.raises(ValueError, match="different sample times: slow.csv 0.02 s, fast.csv "
                                         "0.01 s"):
        file_sample_time([slow, fast], PARAMETER_FILE)


def test_two_motions_of_one_name_are_refused(tmp_path):
    t, q = joint_motion()
    clash = write_csv(tmp_path / "reach_and_inject.csv", ("t", "joint1", "joint2"), t, q)
    with pytest.raises(ValueError, match="two reference motions are named 'reach_and_inject'"):
        check_motions(["reach_and_inject", str(clash)], PARAMETER_FILE)


def test_the_limits_come_from_the_parameter_file(tmp_path):
    t, q = joint_motion(amplitude=(0.9, 0.0))  # about 30 rad/s^2
    path = write_csv(tmp_path / "m.csv", ("t", "joint1", "joint2"), t, q)
    assert check_motions([str(path)], PARAMETER_FILE)
    parameters = yaml.safe_load(PARAMETER_FILE.read_text())
    parameters["trial_manager"]["ros__parameters"]["joint_acceleration_limits"] = [20.0, 200.0]
    strict = tmp_path / "strict.yaml"
    strict.write_text(yaml.safe_dump(parameters))
    assert trial_manager_values(strict)["joint_acceleration_limits"] == [20.0, 200.0]
    with pytest.raises(ValueError, match="joint1 acceleration .* above the arm's limit 20 rad"):
        check_motions([str(path)], strict)


def test_the_run_folder_keeps_a_copy_that_the_nodes_read(tmp_path):
    t, q = joint_motion()
    original = write_csv(tmp_path / "wave.csv", ("t", "joint1", "joint2"), t, q)
    run_dir = tmp_path / "run"
    entries = keep_motion_files(["fast_small_circles", str(original)], run_dir)
    copy = run_dir / "references" / "wave.csv"
    assert entries == ["fast_small_circles", str(copy.resolve())]
    assert copy.read_text() == original.read_text()
    assert keep_motion_files(entries, run_dir) == entries  # the copy itself stays
