"""Step rules as objects: names resolve to rules, a caller's own rule drives the learner,
a failing rule leaves the learner as it was."""

from __future__ import annotations

import numpy as np
import pytest

from aimole_core import (AIMOLE, MODES, RULES, PaperRule, PredictiveRule, Proposal, StepRule,
                         TrustRegionRule, UpdateReport, learn, resolve_rule)
from core_plants import LinearPlant, one_blas_thread  # noqa: F401 (autouse fixture)
from test_core_learning import smooth_reference


class HalfErrorRule(StepRule):
    """A caller's rule: the last input plus half the last error (output 0 driven by input 0);
    it counts what the learner tells it."""

    name = "half_error"
    linear_mean = True

    def __init__(self):
        self.started_with = None
        self.judged = []
        self.trained_on = []

    def start(self, problem, trials):
        self.started_with = [t.index for t in trials]

    def judge(self, problem, trial):
        self.judged.append(trial.index)

    def training_trials(self, problem, trials):
        chosen = list(trials[-2:])
        self.trained_on.append([t.index for t in chosen])
        return chosen

    def propose(self, problem, model, trials):
        last = trials[-1]
        u_next = problem.clip(last.u + 0.5 * problem.error_of(last.x))
        report = UpdateReport(0.0, problem.at_limits(u_next), {}, problem.output_of(last.x))
        return Proposal(u_next, report)


def probed(learner, plant):
    while learner.phase == "probing":
        u = learner.next_input()
        learner.observe(u, plant.run_trial(u))


def test_every_mode_name_resolves_to_its_rule_and_the_default_is_the_first():
    assert MODES == tuple(RULES) and MODES[0] == "predictive"
    for name, cls in (("predictive", PredictiveRule), ("trust_region", TrustRegionRule),
                      ("paper", PaperRule)):
        rule = resolve_rule(name)
        assert type(rule) is cls and rule.name == name
    assert type(resolve_rule(None)) is PredictiveRule
    with pytest.raises(ValueError, match="mode"):
        resolve_rule("gauss_newton")
    with pytest.raises(ValueError, match="StepRule"):
        resolve_rule(object())


def test_a_callers_rule_object_drives_the_learner_and_stays_untouched():
    plant = LinearPlant()
    reference = smooth_reference(30, [0.3, -0.2], plant.c @ plant.x0)
    mine = HalfErrorRule()
    learner = AIMOLE(reference, plant.c, 0.05, mode=mine)
    assert learner.mode == "half_error"
    probed(learner, plant)
    probes = learner.num_trials
    assert learner.rule.started_with == list(range(probes)) and learner.rule.judged == []
    assert learner.model is not None and np.any(learner.model.linear_gain)  # linear_mean honoured
    for _ in range(3):
        u = learner.next_input()
        x = plant.run_trial(u)
        learner.observe(u, x)
        expected = u + 0.5 * (reference - x[1:] @ plant.c.T)
        np.testing.assert_allclose(learner.next_input(), expected, rtol=0, atol=1e-12)
    assert learner.rule.judged == [probes, probes + 1, probes + 2]
    assert learner.rule.trained_on[-1] == [probes + 1, probes + 2]
    assert learner.last_report.seconds["fit"] > 0.0
    # the caller's instance was copied, never changed
    assert mine.started_with is None and mine.judged == [] and mine.trained_on == []
    result = learn(plant, reference, plant.c, 0.05, trials=probes + 2, mode=mine)
    assert result.mode == "half_error" and len(result.inputs) == probes + 2


def test_a_failing_rule_leaves_the_learner_and_its_rule_as_they_were():
    class FailsOnce(HalfErrorRule):
        fail = True

        def propose(self, problem, model, trials):
            if FailsOnce.fail:
                raise RuntimeError("solver broke")
            return super().propose(problem, model, trials)

    plant = LinearPlant()
    reference = smooth_reference(30, [0.3, -0.2], plant.c @ plant.x0)
    learner = AIMOLE(reference, plant.c, 0.05, mode=FailsOnce())
    # probing ends inside observe, so the first learning proposal is made there
    while learner.phase == "probing":
        u = learner.next_input()
        x = plant.run_trial(u)
        before = (learner.num_trials, learner.phase, learner.next_input().copy())
        try:
            learner.observe(u, x)
        except RuntimeError:
            assert (learner.num_trials, learner.phase) == before[:2]
            np.testing.assert_array_equal(learner.next_input(), before[2])
            assert learner.rule.started_with is None  # the rule's state was not committed
            FailsOnce.fail = False
            learner.observe(u, x)
    assert not FailsOnce.fail  # the failure happened
    assert learner.phase == "learning" and learner.rule.started_with is not None
