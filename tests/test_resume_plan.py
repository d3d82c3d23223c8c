"""Where a resumed run continues, and with which input, from a recorded bag (no nodes)."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest
import threadpoolctl
from offline_learning_bag import SAMPLE_TIME, write_learning_bag
from ros_harness import PARAMETER_FILE, arm_trial, short_reference

from aimole_ros.experiment import experiment_environment
from aimole_ros.recorded_experiment import RecordedExperiment, ReferenceRecord
from aimole_ros.replay import DEFAULT_TOLERANCE, learnable_trials
from aimole_ros.resume import resume_plan, resumed_learner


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


def test_a_resumed_run_is_not_resumed_again(recorded_runs, monkeypatch):
    """A bag whose trials start after the first came from a resumed run: refused, not learned
    afresh from trial 1."""
    _, longer = recorded_runs
    experiment = RecordedExperiment.from_bag(longer / "bag")
    record = experiment.references["reach_and_inject"]
    record.trials = record.trials[2:]  # what the bag of a run resumed at trial 3 holds
    assert learnable_trials(record) == []
    monkeypatch.setattr(RecordedExperiment, "from_bag", classmethod(lambda cls, bag: experiment))
    with pytest.raises(ValueError, match="from trial 3 on: that run resumed another one"):
        resume_plan(longer, 6, PARAMETER_FILE)


def test_the_learner_node_refuses_to_resume_with_another_configuration(recorded_runs):
    short, _ = recorded_runs
    done = subprocess.run(
        [sys.executable, "-m", "aimole_ros.learner_node", "--ros-args", "--params-file",
         str(PARAMETER_FILE), "-p", f"resume_bag:={short / 'bag'}", "-p", "seed:=5"],
        env=experiment_environment(), capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stdout + done.stderr
    assert "resume_bag: recorded learner configuration" in done.stderr
    assert "Traceback" not in done.stderr
