"""Operating a rig through real processes and loopback DDS: motions from CSV files learned end
to end, refused files, the learned input kept and executed, an experiment resumed."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from reference_csv import joint_motion, tip_motion, write_csv
from ros_harness import NodeProcesses, run_aimole

from aimole_ros.learned import read_learned_input
from aimole_ros.recorded_experiment import RecordedExperiment
from aimole_ros.replay import DEFAULT_TOLERANCE

TRIALS = 5
JOINTS = ("joint1", "joint2")
pytestmark = pytest.mark.timeout(300)


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    """A joint-space and a needle-tip motion file, 0.8 s each (80 samples)."""
    folder = tmp_path_factory.mktemp("motions")
    t, q = joint_motion(duration=0.8, amplitude=(0.2, -0.15))
    t_tip, tip = tip_motion(duration=0.8)
    return {"wave": write_csv(folder / "wave.csv", ("t", "joint2", "joint1"), t, q[:, ::-1]),
            "circle": write_csv(folder / "circle.csv", ("t", "x", "y"), t_tip, tip)}


@pytest.fixture(scope="module")
def learned_run(files, tmp_path_factory) -> tuple[Path, str]:
    """Both files learned for a few trials by ``aimole experiment --reference``."""
    run_dir = tmp_path_factory.mktemp("learned") / "run"
    done = run_aimole("experiment", "--reference", str(files["wave"]), str(files["circle"]),
                      "--trials", str(TRIALS), "--output", str(run_dir), timeout=280)
    assert done.returncode == 0, done.stdout + done.stderr
    return run_dir, done.stdout


def test_a_joint_space_and_a_tip_space_file_are_learned_end_to_end(files, learned_run):
    run_dir, output = learned_run
    for name in files:
        for trial in range(1, TRIALS + 1):
            assert f"{name} trial {trial}: eps" in output, output
    summary = json.loads((run_dir / "summary.json").read_text())
    assert list(summary) == ["wave", "circle"]
    for name, path in files.items():
        errors = summary[name]["normalized_errors"]
        assert len(errors) == TRIALS and errors[-1] < errors[0], (name, errors)
        # the run folder keeps the motion the nodes learned
        assert (run_dir / "references" / f"{name}.csv").read_text() == path.read_text()


def test_the_learned_input_of_each_motion_is_kept_in_the_run_folder(files, learned_run):
    run_dir, _ = learned_run
    experiment = RecordedExperiment.from_bag(run_dir / "bag")
    for name in files:
        learned = read_learned_input(run_dir / "learned" / f"{name}.csv", JOINTS)
        record = experiment.references[name]
        errors = json.loads((run_dir / "summary.json").read_text())[name]["normalized_errors"]
        trial = record.completed_trials[int(np.argmin(errors))]  # the smallest ||r - y||
        np.testing.assert_array_equal(learned.inputs, trial.inputs)  # bit for bit
        assert learned.sample_time == record.reference.sample_time


@pytest.mark.parametrize("case", ["outside_the_range", "missing"])
def test_a_bad_motion_file_is_refused_before_anything_starts(tmp_path, case):
    if case == "missing":
        path, message = tmp_path / "nothing.csv", "no motion file"
    else:
        t, q = joint_motion(duration=0.6, amplitude=(3.0, 0.0))
        path = write_csv(tmp_path / "far.csv", ("t", "joint1", "joint2"), t, q)
        message = "far.csv line 21: joint1 at 2.2152 rad is outside [-2.1666, 2.1666] rad"
    run_dir = tmp_path / "run"
    done = run_aimole("experiment", "--reference", str(path), "--output", str(run_dir),
                      timeout=60)
    assert done.returncode != 0
    assert message in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert "Traceback" not in done.stderr and not run_dir.exists()


def test_execute_reproduces_the_learned_tip_error(learned_run, tmp_path):
    run_dir, _ = learned_run
    summary = json.loads((run_dir / "summary.json").read_text())["circle"]
    # the tip error of the run's last trial and of the trial whose input was kept (the smallest
    # ||r - y||; on this run the same trial)
    last_rms = summary["tip_rms_mm"][-1]
    learned_rms = summary["tip_rms_mm"][int(np.argmin(summary["normalized_errors"]))]
    execution = tmp_path / "execution"
    done = run_aimole("execute", str(run_dir), "--motion", "circle", "--repeat", "2",
                      "--output", str(execution), timeout=200)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "learned/circle.csv open loop" in done.stdout  # learned without a feedback law
    record = RecordedExperiment.from_bag(execution / "bag").references["circle"]
    learned = read_learned_input(run_dir / "learned" / "circle.csv", JOINTS)
    assert [trial.trial_index for trial in record.completed_trials] == [0, 1]
    for data in record.inputs:  # the learner's input, unchanged, every repetition
        np.testing.assert_array_equal(data.inputs, learned.inputs)
    executed = json.loads((execution / "summary.json").read_text())["circle"]["tip_rms_mm"]
    for repetition, rms in enumerate(executed, start=1):
        assert f"circle trial {repetition}: eps" in done.stdout and f"tip RMS {rms:.3f} mm" in \
            done.stdout
        assert learned_rms / 2 <= rms <= 2 * learned_rms, (rms, learned_rms)
        assert last_rms / 2 <= rms <= 2 * last_rms, (rms, last_rms)


def test_execute_without_the_simulator_drives_the_arm_already_running(learned_run, tmp_path):
    """``--no-sim``: the arm's driver is already up (here the simulator node, started apart as
    a real arm's driver would be); execute starts every other node, runs on it, and leaves it
    running."""
    run_dir, _ = learned_run
    execution = tmp_path / "execution"
    with NodeProcesses(tmp_path) as arm:
        driver = arm.start_node("scara_sim", "sim_scara.scara_sim_node")
        done = run_aimole("execute", str(run_dir), "--motion", "circle", "--no-sim", "--output",
                          str(execution), timeout=200)
        assert done.returncode == 0, done.stdout + done.stderr
        assert driver.poll() is None, arm.log("scara_sim")  # not stopped by execute
    assert not (execution / "logs" / "scara_sim.log").exists()  # it started no simulator
    record = RecordedExperiment.from_bag(execution / "bag").references["circle"]
    assert [trial.trial_index for trial in record.completed_trials] == [0]
    assert "circle trial 1: eps" in done.stdout


def test_execute_refuses_a_motion_that_was_not_learned(learned_run, tmp_path):
    run_dir, _ = learned_run
    done = run_aimole("execute", str(run_dir), "--motion", "nope", "--output",
                      str(tmp_path / "x"), timeout=60)
    assert done.returncode != 0 and "no learned input" in done.stderr
    assert "learned motions there: ['circle', 'wave']" in done.stderr
    assert not (tmp_path / "x").exists()


def test_resume_gives_the_same_next_input_as_an_uninterrupted_run(files, learned_run, tmp_path):
    """A run of the wave stopped after 2 trials, resumed: its input for trial 3 is the one the
    uninterrupted run (same seed) sent for trial 3; that run resumed again: its input for trial
    4 is the one learned from the trials of both parts."""
    run_dir, _ = learned_run
    stopped, resumed = tmp_path / "stopped", tmp_path / "resumed"
    done = run_aimole("experiment", "--reference", str(files["wave"]), "--trials", "2",
                      "--output", str(stopped), timeout=200)
    assert done.returncode == 0, done.stdout + done.stderr
    nothing = run_aimole("experiment", "--resume", str(stopped), "--trials", "2", "--output",
                         str(resumed), timeout=60)
    assert nothing.returncode == 0 and "nothing to resume" in nothing.stdout
    assert not resumed.exists()

    done = run_aimole("experiment", "--resume", str(stopped), "--trials", "3", "--output",
                      str(resumed), timeout=200)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "resuming wave at trial 3" in done.stdout
    record = RecordedExperiment.from_bag(resumed / "bag").references["wave"]
    assert [trial.trial_index for trial in record.trials] == [2]
    first = record.inputs[0]
    assert first.trial_index == 2
    uninterrupted = {data.trial_index: data for data in
                     RecordedExperiment.from_bag(run_dir / "bag").references["wave"].inputs}
    assert first.mode == uninterrupted[2].mode
    deviation = np.max(np.abs(first.inputs - uninterrupted[2].inputs))
    assert deviation <= DEFAULT_TOLERANCE, deviation
    # and it is not the input of an earlier trial: the learner did continue
    assert np.max(np.abs(first.inputs - uninterrupted[1].inputs)) > 1e-3

    # the resumed run resumed in turn: it learns on from the trials of both parts
    again = tmp_path / "again"
    done = run_aimole("experiment", "--resume", str(resumed), "--trials", "4", "--output",
                      str(again), timeout=200)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "resuming wave at trial 4" in done.stdout
    assert (again / "resumed_from").read_text().strip() == str(resumed.resolve())
    record = RecordedExperiment.from_bag(again / "bag").references["wave"]
    assert [trial.trial_index for trial in record.trials] == [3]
    # the simulator restarts with every run (its noise too): the truth is an AIMOLE that
    # observes the trials as the two earlier parts recorded them
    parts = [RecordedExperiment.from_bag(run / "bag") for run in (stopped, resumed)]
    learner = parts[0].config.learner(record.reference.positions, record.reference.sample_time)
    for trial in [t for part in parts for t in part.references["wave"].trials]:
        learner.observe(np.array(trial.inputs), np.array(trial.states))
    assert learner.num_trials == 3
    deviation = np.max(np.abs(record.inputs[0].inputs - learner.next_input()))
    assert record.inputs[0].trial_index == 3 and deviation <= DEFAULT_TOLERANCE, deviation


def test_the_commands_are_listed_with_their_options():
    top = run_aimole("--help", timeout=60)
    assert top.returncode == 0 and "execute" in top.stdout
    execute = run_aimole("execute", "--help", timeout=60)
    for option in ("--motion", "--repeat", "--open-loop", "--no-sim", "--output"):
        assert option in execute.stdout
    experiment = run_aimole("experiment", "--help", timeout=60)
    assert "--reference FILE" in experiment.stdout and "--resume RUN" in experiment.stdout
    replay = run_aimole("replay", "--help", timeout=60)
    assert "--include-commands" in replay.stdout
    node = subprocess.run([sys.executable, "-m", "aimole_ros.learned_input_node", "--help"],
                          capture_output=True, text=True, timeout=60)
    assert node.returncode == 0
    for param in ("input_file", "feedback_file", "trials_per_reference", "joint_names"):
        assert f"  {param} (" in node.stdout


@pytest.mark.parametrize("arguments, message", [
    (["--resume", "nowhere"], "nowhere holds no recorded bag"),
    (["--resume", "nowhere", "--references", "reach_and_inject"], "give no --references"),
])
def test_a_resume_that_cannot_be_done_is_refused_in_one_line(tmp_path, arguments, message):
    done = run_aimole("experiment", *arguments, "--output", str(tmp_path / "run"), timeout=60)
    assert done.returncode != 0 and message in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and not (tmp_path / "run").exists()
