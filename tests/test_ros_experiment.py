"""``aimole experiment`` end to end: four node processes, DDS on loopback, a run folder.

The command runs as a user runs it (``python -m aimole_ros.cli``, as the ``aimole`` console
script does); the run folder is then checked with independent readers: ``rosbags`` opens the
bag, and the summary must agree with the trial results in it.
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader

from aimole_ros.experiment import experiment_environment
from scara_task import forward_kinematics

REFERENCES = ("fast_small_circles", "reach_and_inject")
TRIALS = 4
# The shortest trials the motions allow (50 samples): a GP update on 100 samples took 10-150 s
# on the 2-core CI machine, on 50 samples mostly under a second.
DURATION = "0.5"


def _aimole(*arguments: str, timeout: float) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "aimole_ros.cli", *arguments],
        env=experiment_environment(), capture_output=True, text=True, timeout=timeout,
    )


def _processes_mentioning(text: str) -> list[str]:
    """Command lines of live processes that contain ``text`` (our nodes carry the run folder)."""
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            command = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if text in command and int(pid) != os.getpid():
            found.append(command)
    return found


def test_help_lists_the_subcommands_and_options():
    top = _aimole("--help", timeout=60)
    assert top.returncode == 0 and "experiment" in top.stdout and "replay" in top.stdout
    assert "serve" in top.stdout
    serve = _aimole("serve", "--help", timeout=60)
    for option in ("--no-sim", "--timing", "--mode", "--seed", "--output", "--params-file"):
        assert option in serve.stdout
    experiment = _aimole("experiment", "--help", timeout=60)
    for option in ("--references", "--trials", "--duration", "--mode", "--timing", "--seed", "--output",
                   "--target-tip-rms", "--sample-time", "--feedback"):
        assert option in experiment.stdout


@pytest.fixture(scope="module")
def short_run(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    """A short experiment that learns (probe, then updates), as a user runs it."""
    run_dir = tmp_path_factory.mktemp("short") / "run"
    completed = _aimole(
        "experiment", "--references", *REFERENCES, "--trials", str(TRIALS), "--duration", DURATION,
        "--output", str(run_dir), timeout=280,
    )
    return run_dir, completed


@pytest.mark.timeout(300)
def test_short_experiment_learns_and_writes_the_run_folder(short_run):
    run_dir, completed = short_run
    assert completed.returncode == 0, completed.stdout + completed.stderr
    assert str(run_dir.resolve()) in completed.stdout  # the folder is printed
    for name in REFERENCES:  # progress is shown per trial as it happens
        for trial in range(1, TRIALS + 1):
            assert f"{name} trial {trial}: eps" in completed.stdout, completed.stdout
    assert not _processes_mentioning(str(run_dir)), "a node outlived the experiment"

    for name in ("summary.json", "report.md", "bag/metadata.yaml"):
        assert (run_dir / name).is_file(), name
    listed = yaml.safe_load((run_dir / "bag" / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"]["relative_file_paths"]
    assert sorted(p.name for p in (run_dir / "bag").glob("*.mcap")) == sorted(listed)
    assert len(listed) >= len(REFERENCES) * TRIALS  # one closed file per trial at least
    assert len(list(run_dir.glob("*.png"))) >= 4

    summary = json.loads((run_dir / "summary.json").read_text())
    assert set(summary) == set(REFERENCES)
    for name in REFERENCES:
        errors = summary[name]["normalized_errors"]
        assert len(errors) == TRIALS and len(summary[name]["tip_rms_mm"]) == TRIALS
        assert len(summary[name]["tip_max_mm"]) == TRIALS and summary[name]["mode"]
        assert errors[0] == 1.0 and errors[-1] < errors[0], f"{name}: eps did not fall: {errors}"

    with AnyReader([run_dir / "bag"]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts["/aimole/trial_result"] == TRIALS * len(REFERENCES)
    assert counts["/aimole/progress"] == TRIALS * len(REFERENCES)
    assert counts["/aimole/input_trajectory"] == TRIALS * len(REFERENCES)
    assert counts["/aimole/reference"] == len(REFERENCES)


def _recorded(run_dir: Path) -> tuple[dict, dict]:
    """From the bag, per reference name: the reference message, and its trial results by index."""
    references, results = {}, {}
    with AnyReader([run_dir / "bag"]) as reader:
        for connection, _, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            if connection.topic == "/aimole/reference":
                references[msg.header.frame_id] = msg  # the name travels in frame_id
            elif connection.topic == "/aimole/trial_result":
                results.setdefault(msg.reference_name, {})[msg.trial_index] = msg
    return references, results


@pytest.mark.timeout(300)
def test_the_summary_is_what_the_bags_trial_results_give(short_run):
    """Normalised error and needle-tip error recomputed here from the recorded reference and
    states (numpy and the arm's forward kinematics), against ``summary.json``."""
    run_dir, completed = short_run
    assert completed.returncode == 0, completed.stdout + completed.stderr
    summary = json.loads((run_dir / "summary.json").read_text())
    references, results = _recorded(run_dir)
    assert sorted(references) == sorted(results) == sorted(REFERENCES)
    for name in REFERENCES:
        reference = references[name]
        joints = list(reference.joint_names)
        target = np.array([point.positions for point in reference.points])
        errors, rms, peak = [], [], []
        for index in range(TRIALS):
            trial = results[name][index]
            names = list(trial.state_names)
            states = np.asarray(trial.states).reshape(len(target) + 1, len(names))
            measured = states[1:, [names.index(f"{joint}_position") for joint in joints]]
            errors.append(np.linalg.norm(target - measured))
            tip = np.linalg.norm(forward_kinematics(measured) - forward_kinematics(target), axis=1)
            rms.append(1e3 * np.sqrt(np.mean(tip**2)))
            peak.append(1e3 * tip.max())
        np.testing.assert_allclose(summary[name]["normalized_errors"], np.array(errors) / errors[0],
                                   rtol=1e-12)
        np.testing.assert_allclose(summary[name]["tip_rms_mm"], rms, rtol=1e-9)
        np.testing.assert_allclose(summary[name]["tip_max_mm"], peak, rtol=1e-9)


@pytest.mark.timeout(300)
def test_the_bag_of_a_learning_run_verifies(short_run):
    """``aimole replay --verify`` re-runs the learner offline on the bag the nodes recorded and
    gets every input the learner node sent."""
    run_dir, completed = short_run
    assert completed.returncode == 0, completed.stdout + completed.stderr
    replay = _aimole("replay", str(run_dir / "bag"), "--verify", "--output", str(run_dir / "replay"),
                     timeout=280)
    assert replay.returncode == 0, replay.stdout + replay.stderr
    for name in REFERENCES:
        assert f"verify {name}: PASS {TRIALS} inputs compared" in replay.stdout, replay.stdout


def _parameter_file_with(tmp_path: Path, **trial_manager: float) -> Path:
    """The package's parameter file with some trial manager values replaced."""
    config = Path(__file__).resolve().parents[1] / "aimole_ros" / "config" / "aimole.yaml"
    parameters = yaml.safe_load(config.read_text())
    parameters["trial_manager"]["ros__parameters"].update(trial_manager)
    parameter_file = tmp_path / "params.yaml"
    parameter_file.write_text(yaml.safe_dump(parameters))
    return parameter_file


def test_a_failing_node_fails_the_experiment_and_stops_the_others(tmp_path):
    # the command line checks its own arguments; a parameter file can still hold a value a node
    # refuses, and then that node fails at start
    parameter_file = _parameter_file_with(tmp_path, robot_timeout=-1.0)
    run_dir = tmp_path / "run"
    completed = _aimole("experiment", "--params-file", str(parameter_file), "--trials", "1",
                        "--output", str(run_dir), timeout=120)
    assert completed.returncode != 0
    assert "trial_manager failed" in completed.stdout and "robot_timeout" in completed.stdout
    assert not _processes_mentioning(str(run_dir)), "a node outlived the experiment"


def test_safety_limits_that_refuse_the_motions_stop_the_experiment_before_any_node(tmp_path):
    # the motions are checked with the trial manager's limits before anything starts
    parameter_file = _parameter_file_with(tmp_path, tracking_error_margin=-1.0)
    run_dir = tmp_path / "run"
    completed = _aimole("experiment", "--params-file", str(parameter_file), "--trials", "1",
                        "--output", str(run_dir), timeout=120)
    assert completed.returncode != 0
    assert completed.stderr.strip().splitlines() == [
        "aimole experiment: tracking_error_margin must be positive, got -1.0"]
    assert not run_dir.exists()


@pytest.mark.timeout(300)
def test_the_sample_time_option_runs_the_rig_at_that_rate(tmp_path):
    # another rate than the parameter file's 100 Hz (a 1 kHz controller: 0.001), here 200 Hz
    # on the shortest motions, two trials (the probes), to keep the test short
    run_dir = tmp_path / "run"
    completed = _aimole("experiment", "--references", "reach_and_inject", "--trials", "2",
                        "--duration", DURATION, "--sample-time", "0.005", "--output",
                        str(run_dir), timeout=280)
    assert completed.returncode == 0, completed.stdout + completed.stderr
    with AnyReader([run_dir / "bag"]) as reader:
        wanted = [c for c in reader.connections
                  if c.topic in ("/aimole/reference", "/aimole/trial_result")]
        messages = {c.topic: reader.deserialize(raw, c.msgtype)
                    for c, _, raw in reader.messages(connections=wanted)}
    points = messages["/aimole/reference"].points
    assert len(points) == 100
    last = points[-1].time_from_start
    assert last.sec + 1e-9 * last.nanosec == pytest.approx(float(DURATION))
    assert messages["/aimole/trial_result"].sample_time == pytest.approx(0.005)
    assert "sample_time=0.005" in (run_dir / "logs" / "scara_sim.log").read_text()
    # the learner works at its own 10 ms (aimole_core.sample_hold) and says so
    assert "each learned input held for 2 samples" in (run_dir / "logs" / "learner.log").read_text()


@pytest.mark.parametrize("arguments, message", [
    (["--sample-time", "-0.001"], "--sample-time must be a number of seconds"),
    (["--sample-time", "nan"], "--sample-time must be a number of seconds"),
    (["--duration", "-1"], "--duration must be a finite number"),
    (["--duration", "nan"], "--duration must be a finite number"),
    (["--references", "nonexistent"], "invalid choice: 'nonexistent'"),
    (["--trials", "0"], "--trials must be at least 1"),
])
def test_bad_arguments_are_refused_before_anything_starts(tmp_path, arguments, message):
    run_dir = tmp_path / "run"
    completed = _aimole("experiment", *arguments, "--output", str(run_dir), timeout=60)
    assert completed.returncode != 0
    assert message in completed.stderr and "Traceback" not in completed.stderr
    assert not run_dir.exists() and not _processes_mentioning(str(run_dir))


def test_ctrl_c_stops_every_node_and_leaves_a_readable_bag(tmp_path):
    run_dir = tmp_path / "run"
    # many trials, so that the run is surely still going when the interrupt arrives (it stops
    # the run long before they are done); the first finished trial is read from the
    # experiment's own output as it happens, not from a node's (buffered) log file
    experiment = subprocess.Popen(
        [sys.executable, "-m", "aimole_ros.cli", "experiment", "--references", "reach_and_inject",
         "--trials", "60", "--duration", DURATION, "--output", str(run_dir)],
        env=experiment_environment(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    seen = []
    try:
        deadline = time.monotonic() + 90.0
        while not any("trial 1:" in line for line in seen):
            assert time.monotonic() < deadline and experiment.poll() is None, "no trial within 90 s"
            ready, _, _ = select.select([experiment.stdout], [], [], 1.0)
            if ready:
                seen.append(experiment.stdout.readline())
        experiment.send_signal(signal.SIGINT)
        rest, _ = experiment.communicate(timeout=60)
        output = "".join(seen) + rest
    finally:
        if experiment.poll() is None:
            experiment.kill()
    assert experiment.returncode == 130, output
    assert "interrupted" in output and str(run_dir.resolve()) in output
    assert not _processes_mentioning(str(run_dir)), "a node outlived the experiment"
    with AnyReader([run_dir / "bag"]) as reader:
        results = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()
                   if c.topic == "/aimole/trial_result"]
        commands = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()
                    if c.topic == "/effort_controller/commands"]
    assert results and not results[0].aborted
    assert results[-1].aborted and "interrupted" in results[-1].abort_reason  # the trial it cut
    assert list(commands[-1].data) == [0.0, 0.0]  # the trial manager left the arm unpowered
