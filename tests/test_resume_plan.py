"""Where a resumed run continues, and with which input, from a recorded bag (no nodes)."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import threadpoolctl
from offline_learning_bag import SAMPLE_TIME, write_learning_bag
from ros_harness import PARAMETER_FILE, arm_trial, short_reference

from aimole_ros import topics
from aimole_ros.bag import Bag, BagWriter
from aimole_ros.experiment import experiment_environment
from aimole_ros.recorded_experiment import RecordedExperiment, ReferenceRecord
from aimole_ros.replay import DEFAULT_TOLERANCE, learnable_trials
from aimole_ros.resume import resume_plan, resumed_learner, run_parts
from aimole_ros.rig import RESUMED_FROM


@pytest.fixture(scope="module", autouse=True)
def single_threaded_blas():
    """One BLAS thread: fast GP fits on a loaded machine (recording and re-run share it)."""
    with threadpoolctl.threadpool_limits(limits=1, user_api="blas"):
        yield


def test_learnable_trials_end_at_an_interrupted_trial():
    reference = short_reference("sweep")
    trials = [arm_trial(i, "sweep", np.zeros((reference.num_samples, 2))) for i in range(3)]
    cut = dataclasses.replace(trials[2], aborted=True, abort_reason="interrupted (SIGINT/SIGTERM)")
    record = ReferenceRecord("sweep", reference, trials=[trials[0], trials[1], cut])
    assert learnable_trials(record) == trials[:2]
    # a result out of sequence (a trial index the learner was not waiting for) is not learned
    record = ReferenceRecord("sweep", reference, trials=[trials[0], trials[2]])
    assert learnable_trials(record) == trials[:1]


@pytest.fixture(scope="module")
def recorded_runs(tmp_path_factory):
    """The same learning recorded for 3 and for 4 trials (same seed: the first 3 agree)."""
    folder = tmp_path_factory.mktemp("resume")
    for trials in (3, 4):
        write_learning_bag(folder / f"run{trials}" / "bag", trials=trials)
    return folder / "run3", folder / "run4"


def test_resume_plan_continues_each_motion_after_its_recorded_trials(recorded_runs):
    short, _ = recorded_runs
    plan = resume_plan(short, 6, PARAMETER_FILE)
    assert plan.entries == ["reach_and_inject"] and plan.first_trials == [3]
    assert plan.sample_time == SAMPLE_TIME and plan.duration == pytest.approx(0.5)
    done = resume_plan(short, 3, PARAMETER_FILE)
    assert done.entries == [] and done.finished == ["reach_and_inject"]


def test_the_resumed_learner_proposes_what_the_longer_run_sent_next(recorded_runs):
    short, longer = recorded_runs
    experiment = RecordedExperiment.from_bag(short / "bag")
    record = experiment.references["reach_and_inject"]
    learner, index, inputs = resumed_learner(experiment, experiment.config, record.reference)
    assert index == 3 and learner.num_trials == 3
    sent = {data.trial_index: data.inputs for data in
            RecordedExperiment.from_bag(longer / "bag").references["reach_and_inject"].inputs}
    assert np.max(np.abs(inputs - sent[3])) <= DEFAULT_TOLERANCE
    other = dataclasses.replace(experiment.config, seed=experiment.config.seed + 1)
    with pytest.raises(ValueError, match="differs from the recorded"):
        resumed_learner(experiment, other, record.reference)


def _split_run(run_dir: Path, folder: Path, cut: int) -> tuple[Path, Path]:
    """The recorded run as if interrupted before trial ``cut`` and resumed: two run folders,
    the second naming the first (raw messages copied; configuration and reference in both, the
    input for trial ``cut`` in both, as each run's learner sent it)."""
    first, second = folder / "first", folder / "second"
    source = Bag(run_dir / "bag")
    with BagWriter(first / "bag", topics.EXPERIMENT_TOPICS) as early, \
            BagWriter(second / "bag", topics.EXPERIMENT_TOPICS) as late:
        for raw, message in source.messages(topics.EXPERIMENT_TOPICS):
            index = getattr(message, "trial_index", None)
            if index is None or index < cut or (raw.topic == topics.INPUT_TRAJECTORY and index == cut):
                early.write(raw.topic, raw.data, raw.log_time_ns)
            if index is None or index >= cut:
                late.write(raw.topic, raw.data, raw.log_time_ns + 10**12)  # recorded later
    (second / RESUMED_FROM).write_text(f"{first.resolve()}\n")
    return first, second


def test_a_resumed_run_resumes_from_the_trials_of_every_part(recorded_runs, tmp_path):
    _, longer = recorded_runs
    first, second = _split_run(longer, tmp_path, cut=2)
    assert run_parts(second) == [first.resolve(), second.resolve()]
    plan = resume_plan(second, 6, PARAMETER_FILE)
    assert plan.entries == ["reach_and_inject"] and plan.first_trials == [4]
    assert plan.bags == [first.resolve() / "bag", second.resolve() / "bag"]
    chained = RecordedExperiment.from_bags(plan.bags)
    whole = RecordedExperiment.from_bag(longer / "bag")
    record = chained.references["reach_and_inject"]
    assert [t.trial_index for t in learnable_trials(record)] == [0, 1, 2, 3]
    _, index, inputs = resumed_learner(chained, chained.config, record.reference)
    _, whole_index, whole_inputs = resumed_learner(whole, whole.config, record.reference)
    assert index == whole_index == 4
    np.testing.assert_array_equal(inputs, whole_inputs)  # the same trials, observed in order


def test_a_part_that_lost_its_earlier_parts_is_refused(recorded_runs, tmp_path):
    _, longer = recorded_runs
    first, second = _split_run(longer, tmp_path, cut=2)
    (second / RESUMED_FROM).unlink()  # e.g. copied without the file
    with pytest.raises(ValueError, match="recorded from trial 3 on only: the run folder with its first"):
        resume_plan(second, 6, PARAMETER_FILE)
    (second / RESUMED_FROM).write_text(f"{tmp_path / 'moved'}\n")
    with pytest.raises(ValueError, match="which holds no recorded bag"):
        resume_plan(second, 6, PARAMETER_FILE)
    (second / RESUMED_FROM).write_text(f"{first.resolve()}\n")
    (first / RESUMED_FROM).write_text(f"{second.resolve()}\n")
    with pytest.raises(ValueError, match="closes a loop of resumed runs"):
        resume_plan(second, 6, PARAMETER_FILE)


def test_parts_recorded_with_other_learner_configurations_are_refused(recorded_runs, tmp_path):
    short, _ = recorded_runs
    other = tmp_path / "other"
    write_learning_bag(other / "bag", trials=1, seed=7)
    with pytest.raises(ValueError, match="the part before it with"):
        RecordedExperiment.from_bags([short / "bag", other / "bag"])


def test_the_learner_node_refuses_to_resume_with_another_configuration(recorded_runs):
    short, _ = recorded_runs
    done = subprocess.run(
        [sys.executable, "-m", "aimole_ros.learner_node", "--ros-args", "--params-file",
         str(PARAMETER_FILE), "-p", f"resume_bags:=[{str(short / 'bag')!r}]", "-p", "seed:=5"],
        env=experiment_environment(), capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stdout + done.stderr
    assert "resume_bags: recorded learner configuration" in done.stderr
    assert "Traceback" not in done.stderr
