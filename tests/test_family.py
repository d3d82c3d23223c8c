"""The randomised plant family (benchmarks/plant_family.py) and the targets (benchmarks/targets.py).

The family must be what the issue asks for and the benchmark claims: the same member for the
same seed, every motion starting and ending at home at rest inside the joint limits (with the
margin) and within half the torque limits, parameters inside their ranges, tuning and held-out
members disjoint. The targets' functions are checked on synthetic sequences with known answers.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import plant_family as family  # noqa: E402
import yaml  # noqa: E402
from trial_records import RIG_PARAMETERS, rig_joint_range, trial_records  # noqa: E402
from sim_scara import HOME_POSE, ScaraParams, reference_torques  # noqa: E402
from paired_runs import figure_of, paired_ratios, report, runs_of, summary  # noqa: E402
from targets import (first_trial, group_runs, median_worst, noise_floor, run_figures,  # noqa: E402
                     stall_windows, targets_table, value_at, verdict_table, verdicts,
                     wild_trials)

#: Members checked in full (each takes a few milliseconds).
CHECKED = family.TUNING_SEEDS + family.HELD_OUT_SEEDS


@pytest.fixture(scope="module")
def members():
    return family.members(CHECKED)


# ---------------------------------------------------------------- the family


def test_same_seed_same_member():
    first, again = family.member(1003), family.member(1003)
    assert first.params == again.params
    assert first.noise_scale == again.noise_scale and first.motion == again.motion
    np.testing.assert_array_equal(first.reference, again.reference)
    assert family.member(1004).params != first.params


def test_tuning_and_held_out_disjoint():
    assert not set(family.TUNING_SEEDS) & set(family.HELD_OUT_SEEDS)
    assert len(family.TUNING_SEEDS) >= 10 and len(family.HELD_OUT_SEEDS) >= 10
    assert family.held_out_members(2)[0].name == "held-out 1000"
    assert family.tuning_members(1)[0].name == "tuning 0"
    assert family.family_group("held-out 1003") == "held-out family"
    assert family.family_group("tuning 3") == "tuning family"
    assert family.family_group("default") is None
    assert family.family_group("payload +50 %") is None


def test_motions_start_and_end_at_home_at_rest(members):
    home = np.asarray(HOME_POSE)
    h = 1e-4
    for m in members:
        motion, duration = m.motion, m.duration
        np.testing.assert_allclose(motion.at(np.array([0.0, duration])), [home, home], atol=1e-12)
        np.testing.assert_allclose(m.reference[-1], home, atol=1e-12)
        # at rest (zero velocity and acceleration) the pose leaves home with the cube of time:
        # doubling the time from the end multiplies the distance by 8 (by 2 with a velocity)
        for sign, end in ((1.0, 0.0), (-1.0, duration)):
            near, far = (np.linalg.norm(motion.at(np.array(end + sign * k * h)) - home)
                         for k in (1, 2))
            assert near > 0.0 and 7.5 < far / near < 8.5, (m.name, end, far / near)
        assert 1.0 <= duration <= 6.0
        assert m.reference.shape == (int(round(duration / family.SAMPLE_TIME)), 2)


def test_motions_respect_limits_margin_and_torques(members):
    for m in members:
        p = m.params
        t = np.arange(1, int(round(m.duration / family.CHECK_SAMPLE_TIME)) + 1) \
            * family.CHECK_SAMPLE_TIME
        q = m.motion.at(t)
        assert np.all(q >= np.asarray(p.joint_lower) + family.JOINT_MARGIN), m.name
        assert np.all(q <= np.asarray(p.joint_upper) - family.JOINT_MARGIN), m.name
        assert np.all(q[:, 1] >= family.ELBOW_MIN), m.name
        torques = reference_torques(q, family.CHECK_SAMPLE_TIME, p)
        assert np.all(np.abs(torques) <= family.TORQUE_FRACTION * np.asarray(p.torque_limits))
        assert family.infeasibility(m.motion, p) is None


def test_infeasible_motions_are_rejected():
    p = ScaraParams()
    home = tuple(HOME_POSE)
    too_far = family.Motion(3.0, (home, (2.4, home[1]), home), (0.0, 1.5, 3.0), (0.0,) * 5)
    assert family.infeasibility(too_far, p) == "joint limits"
    too_fast = family.Motion(0.4, (home, (1.0, 1.0), home), (0.0, 0.2, 0.4), (0.0,) * 5)
    assert family.infeasibility(too_fast, p) == "torque"
    straight = family.Motion(3.0, (home, (0.0, 0.1), home), (0.0, 1.5, 3.0), (0.0,) * 5)
    assert family.infeasibility(straight, p) == "elbow"


def test_parameter_ranges(members):
    base = ScaraParams()
    seen_backlash, seen_elastic = set(), set()
    for m in members:
        p = m.params
        assert 0.0 <= p.payload_mass <= 1.0
        for c, d in zip(p.coulomb_friction, base.coulomb_friction):
            assert 0.0 <= c <= 3.0 * d
        assert 0.005 <= p.friction_velocity <= 0.2
        for name in ("link_lengths", "gear_ratios"):
            for value, default in zip(getattr(p, name), getattr(base, name)):
                assert 0.8 * default <= value <= 1.2 * default, (m.name, name)
        # centres of mass and torque limits follow their link and gear
        np.testing.assert_allclose(np.divide(p.link_com, base.link_com),
                                   np.divide(p.link_lengths, base.link_lengths))
        np.testing.assert_allclose(np.divide(p.torque_limits, base.torque_limits),
                                   np.divide(p.gear_ratios, base.gear_ratios))
        assert 1.0 <= m.noise_scale <= 5.0
        assert p.backlash in (0.0, family.BACKLASH)
        seen_backlash.add(p.backlash > 0)
        seen_elastic.add(p.elastic_payload)
    assert seen_backlash == {True, False} and seen_elastic == {True, False}


def test_friction_velocity_is_log_uniform():
    rng = np.random.default_rng(0)
    draws = np.array([family.draw_params(rng)[0].friction_velocity for _ in range(2000)])
    logs = np.log(draws)
    low, high = math.log(0.005), math.log(0.2)
    # uniform in log: half the draws below the geometric middle, a quarter in each quarter
    assert abs(np.mean(logs < 0.5 * (low + high)) - 0.5) < 0.04
    assert abs(np.mean(logs < low + 0.25 * (high - low)) - 0.25) < 0.04


def test_member_rejects_bad_seed():
    with pytest.raises(ValueError):
        family.member(-1)
    with pytest.raises(ValueError):
        family.held_out_members(0)


# ---------------------------------------------------------------- the targets


def test_first_trial_and_value_at():
    eps = [1.0, 0.9, 0.15, 0.3, 0.01]
    assert first_trial(eps, 0.2) == 3
    assert first_trial(eps, 0.02) == 5
    assert first_trial(eps, 0.005) is None
    assert first_trial(eps, 1.0) == 1  # at the threshold counts as reached
    assert value_at(eps, 5) == 0.01 and value_at(eps, 10) is None
    assert value_at([0.05], 15) == 0.05  # a one-trial run (feedback) at every trial


def test_wild_trials():
    assert wild_trials([1.0, 1.5, 1.51, 5.2, 0.1]) == 2


def run_record(eps15, tip, eps=(1.0, 0.5)):
    return {"eps15": eps15, "tip_rms_mm": tip, "eps": list(eps)}


def test_paired_runs_ratios_known_answers():
    base = {"_run": {"wall_s": 3.0},
            "aimole | held-out 1000 | random motion | 1000": run_record(0.01, 1.0, (1.0, 2.0)),
            "aimole | held-out 1001 | random motion | 1001": run_record(0.04, 2.0),
            "aimole | held-out 1002 | random motion | 1002": run_record(0.02, 0.5)}
    new = {"aimole | held-out 1000 | random motion | 1000": run_record(0.04, 0.5),
           "aimole | held-out 1001 | random motion | 1001": run_record(0.01, 1.0),
           "aimole | held-out 1003 | random motion | 1003": run_record(0.5, 9.0)}
    base_runs, new_runs = runs_of(base), runs_of(new)
    ratios = paired_ratios(base_runs, new_runs, "eps15")
    assert ratios == {"held-out 1000 | random motion | 1000": 4.0,
                      "held-out 1001 | random motion | 1001": 0.25}  # only the shared runs
    s = summary(ratios)
    assert s["runs"] == 2 and s["better"] == 1 and s["worse"] == 1
    assert s["geometric_mean"] == pytest.approx(1.0) and s["median"] == pytest.approx(2.125)
    assert summary(paired_ratios(base_runs, new_runs, "tip_rms_mm"))["geometric_mean"] == pytest.approx(0.5)
    lines = report(base_runs, new_runs)
    assert lines[-2].endswith("wild trials 1") and lines[-1].endswith("wild trials 0")


def test_paired_runs_say_how_sure_the_geometric_mean_is():
    same = summary({str(k): 0.5 for k in range(10)})
    assert same["interval"] == (0.5, 0.5)
    assert same["sign_p"] == pytest.approx(2 * 0.5**10)  # ten of ten better, two-sided
    rng = np.random.default_rng(5)
    mixed = {str(k): float(np.exp(rng.normal(0.0, 1.0))) for k in range(20)}
    s = summary(mixed)
    low, high = s["interval"]
    assert low < s["geometric_mean"] < high
    # the percentile interval of a mean of 20 normal logs: about +-1.96 sd / sqrt(20)
    logs = np.log(list(mixed.values()))
    half_width = 1.96 * logs.std(ddof=1) / np.sqrt(20)
    assert np.log(high) - np.log(low) == pytest.approx(2 * half_width, rel=0.15)
    assert summary(mixed) == s  # seeded: the same interval on every run
    assert summary({"a": 1.0, "b": 1.0})["sign_p"] == 1.0  # nothing changed
    assert np.isnan(summary({"a": 0.5})["interval"][0])


def test_paired_runs_count_rounding_as_neither_better_nor_worse():
    s = summary({"a": 1.0 + 2e-16, "b": 1.0 - 2e-15, "c": 0.5, "d": 2.0})
    assert s["runs"] == 4 and s["better"] == 1 and s["worse"] == 1


def test_paired_runs_count_a_one_trial_method_s_trial_as_its_last():
    # PD feedback runs one trial and stores no eps15: that trial stands for every trial
    base = {"pd_feedback | default | r | 0": {"eps15": None, "tip_rms_mm": 2.0, "eps": [0.04]}}
    new = {"pd_feedback | default | r | 0": {"eps15": None, "tip_rms_mm": 1.0, "eps": [0.01]}}
    assert figure_of(base["pd_feedback | default | r | 0"], "eps15") == 0.04
    assert paired_ratios(runs_of(base), runs_of(new), "eps15") == {"default | r | 0": 0.25}
    assert report(runs_of(base), runs_of(new))[0] == \
        "default | r | 0: eps@15 0.04 -> 0.01 (x0.25); tip RMS mm @15 2 -> 1 (x0.50)"


def test_paired_runs_pair_two_methods_on_the_same_runs(tmp_path, capsys):
    from paired_runs import main as paired_main

    both = {"aimole | v | r | 0": run_record(0.1, 4.0), "aimole_feedback | v | r | 0": run_record(0.01, 1.0),
            "aimole | v | r | 1": run_record(0.2, 2.0), "aimole_feedback | v | r | 1": run_record(0.4, 1.0)}
    path = tmp_path / "both.json"
    path.write_text(json.dumps(both))
    assert paired_main([str(path), str(path), "--method", "aimole", "--new-method", "aimole_feedback"]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[0] == "v | r | 0: eps@15 0.1 -> 0.01 (x0.10); tip RMS mm @15 4 -> 1 (x0.25)"
    assert "better on 1, worse on 1" in printed[2] and "better on 2, worse on 0" in printed[3]


def test_paired_runs_refuse_what_cannot_be_paired():
    two_methods = {"aimole | v | r | 0": run_record(0.1, 1.0), "pd_ilc | v | r | 0": run_record(0.2, 2.0)}
    with pytest.raises(ValueError, match="several methods"):
        runs_of(two_methods)
    assert list(runs_of(two_methods, "pd_ilc")) == ["v | r | 0"]
    with pytest.raises(ValueError, match="share no run"):
        paired_ratios({"a | r | 0": run_record(0.1, 1.0)}, {"b | r | 0": run_record(0.1, 1.0)}, "eps15")
    with pytest.raises(ValueError, match="not a positive number"):
        paired_ratios({"a | r | 0": run_record(0.0, 1.0)}, {"a | r | 0": run_record(0.1, 1.0)}, "eps15")


def _tip_run(rms, peak, eps=(1.0, 0.5)):
    return {"eps": list(eps), "tip_rms_mm_per_trial": list(rms), "tip_max_mm_per_trial": list(peak)}


def test_disturbance_targets_compare_the_same_seeds_with_and_without_the_disturbance():
    from disturbance_targets import report as disturbance_report, seed_ratios, tip_at, within_tip_targets

    quiet = [0.05] * 10 + [0.04] * 5
    results = {
        "aimole_feedback | default | r | 0": _tip_run([1.0] * 9 + [0.05] + [0.04] * 5, [0.2] * 15),
        "aimole_feedback | default | r | 1": _tip_run([1.0] * 9 + [0.2] + [0.1] * 5, [0.9] * 15),
        "aimole_feedback | default | r | 2": _tip_run(quiet, [0.3] * 15, eps=(1.0, 1.6, 0.1)),
        "aimole_feedback | drift | r | 0": _tip_run([0.1] * 15, [0.4] * 15),
        "aimole_feedback | drift | r | 1": _tip_run([0.6] * 15, [0.9] * 15),
        "pd_feedback | drift | r | 0": _tip_run([0.5], [1.0]),
        "pd_feedback | drift | r | 1": _tip_run([0.5], [1.0]),
    }
    plain = {s: results[f"aimole_feedback | default | r | {s}"] for s in range(3)}
    shaken = {s: results[f"aimole_feedback | drift | r | {s}"] for s in range(2)}
    assert tip_at(plain[1], 10) == 0.2 and tip_at(results["pd_feedback | drift | r | 0"], 15) == 0.5
    assert tip_at(plain[1], 15, "max") == 0.9
    assert seed_ratios(shaken, plain, 10) == pytest.approx([2.0, 3.0])  # seed 2 has no disturbed run
    assert within_tip_targets(plain.values(), 10) == 2  # seed 1: RMS 0.2 at trial 10
    lines = disturbance_report(results, "aimole_feedback", ["pd_feedback"]).splitlines()
    assert lines[0].startswith("r, no disturbance, 3 seeds: trial 10 tip RMS 0.05 / 0.2 mm")
    assert "at trial 10: 2 of 3; trials above eps 1.5: 1" in lines[0]
    # trial 10: disturbed median 0.35 over the undisturbed median of seeds 0-1, 0.125: 2.8x;
    # the baseline's 0.5 is worse than 0.35
    assert ("trial 10: 0.35 / 0.6 mm, 2.8x the same seeds' undisturbed median (per seed 2-3x), "
            "pd_feedback 0.5, better than every baseline: yes") in lines[1]
    assert "trial 15: 0.35 / 0.6 mm, 5x" in lines[1] and "(per seed 2.5-6x)" in lines[1]


def test_stall_windows_known_answers():
    # halving exactly every 3 trials: no stall
    assert stall_windows([1, 1, 1, 0.5, 0.5, 0.5, 0.25], floor=0.0) == 0
    # flat from trial 1 to 6: windows ending at trials 4, 5, 6 stall
    assert stall_windows([1, 1, 1, 1, 1, 1], floor=0.0) == 3
    # a drop of only 40 % per window stalls in every window
    assert stall_windows([1.0, 0.8, 0.7, 0.6, 0.5, 0.45], floor=0.0) == 3
    # the best so far counts: a bad trial after a good one is no stall by itself
    assert stall_windows([1, 0.4, 0.1, 2.0, 0.05, 0.02], floor=0.0) == 0
    # within 3x the floor there is no more requirement
    assert stall_windows([1, 0.1, 0.01, 0.01, 0.01, 0.01, 0.01], floor=0.004) == 0
    assert stall_windows([1, 0.1, 0.01, 0.01, 0.01, 0.01, 0.01], floor=0.001) == 2
    # reaching the noise band inside a window counts as progress
    assert stall_windows([1, 1, 1, 0.029], floor=0.01) == 0
    assert stall_windows([1, 1], floor=0.0) == 0


def test_noise_floor_formula():
    # two angles, 2e-5 rad each, no encoder: sqrt(300 * 2 * 4e-10) / 0.5
    assert noise_floor([2e-5, 2e-5], 0.0, 300, 0.5) == pytest.approx(math.sqrt(2.4e-7) / 0.5)
    q = 1e-4
    assert noise_floor([0.0, 0.0], q, 12, 1.0) == pytest.approx(math.sqrt(2 * 12 * q * q / 12))
    with pytest.raises(ValueError):
        noise_floor([1e-5, 1e-5], 0.0, 10, 0.0)


def test_noise_floor_matches_simulated_noise():
    """The formula against the norm of the sensors' own error on an arm at rest."""
    from sim_scara import ScaraArm

    arm = ScaraArm(ScaraParams(), 0.01, noise_std=1e-4, seed=3)
    x = arm.run_trial(np.zeros((400, 2)))
    measured = np.linalg.norm(x[1:, :2] - np.asarray(HOME_POSE))
    predicted = noise_floor(arm.noise_std[:2], arm.params.encoder_resolution, 400, 1.0)
    assert measured == pytest.approx(predicted, rel=0.05)


def _run(eps, rms=None, peak=None, floor=0.0):
    run = {"eps": list(eps), "noise_floor": floor}
    if rms is not None:
        run.update(tip_rms_mm_per_trial=list(rms), tip_max_mm_per_trial=list(peak))
    return run


#: A learner meeting every target: eps 1, 0.4, 0.15 ... and tip errors well below the bounds.
GOOD_EPS = [1.0, 0.4, 0.15, 0.07, 0.03, 0.015, 0.008, 0.005, 0.0035, 0.0025, 0.0022, 0.002,
            0.002, 0.002, 0.002]
GOOD_RMS = [10 * e for e in GOOD_EPS]
GOOD_MAX = [30 * e for e in GOOD_EPS]


def test_run_figures_and_aggregation():
    f = run_figures(_run(GOOD_EPS, GOOD_RMS, GOOD_MAX, floor=0.001))
    assert (f["to_0.2"], f["to_0.02"], f["to_0.005"]) == (3, 6, 8)
    assert f["eps5"] == 0.03 and f["eps10"] == 0.0025 and f["eps15"] == 0.002
    assert f["to_tip_rms"] == 7 and f["to_tip_max"] == 6
    assert f["tip_rms15"] == pytest.approx(0.02) and f["wild"] == 0 and f["stalls"] == 0
    assert median_worst([3, 5, None]) == (5.0, math.inf)
    assert median_worst([3, None, None]) == (math.inf, math.inf)
    assert median_worst([1, "missing"]) == ("missing", "missing")
    feedback = run_figures({"eps": [0.05], "tip_rms_mm_per_trial": [0.5],
                            "tip_max_mm_per_trial": [0.8], "noise_floor": 0.001})
    assert feedback["to_0.2"] == "missing" and feedback["eps10"] == 0.05
    assert feedback["tip_rms10"] == 0.5


def test_verdicts_pass_and_fail():
    good = [_run(GOOD_EPS, GOOD_RMS, GOOD_MAX, floor=0.001) for _ in range(3)]
    pd_ilc = [_run([1.0] + [0.5] * 14, [5.0] * 15, [9.0] * 15, floor=0.001)]
    pd_feedback = [_run([0.05], [0.5], [0.8], floor=0.001)]
    baselines = {"pd_ilc": pd_ilc, "pd_feedback": pd_feedback}
    result = verdicts(good, baselines)
    assert all(result[t][0] is True for t in (1, 2, 3, 4)), result
    # one slow seed fails target 1 only
    slow = good[:2] + [_run([1.0, 0.9, 0.5, 0.3, 0.25] + GOOD_EPS[5:], GOOD_RMS, GOOD_MAX, 0.001)]
    result = verdicts(slow, baselines)
    assert result[1][0] is False and "2/3" in result[1][1]
    assert result[2][0] is True
    # one wild trial fails target 3; a stall too
    wild = good[:2] + [_run([1.0, 1.6] + GOOD_EPS[2:], GOOD_RMS, GOOD_MAX, 0.001)]
    assert verdicts(wild, baselines)[3][0] is False
    stalled = good[:2] + [_run([1, 1, 1, 1] + GOOD_EPS[4:], GOOD_RMS, GOOD_MAX, 0.001)]
    assert verdicts(stalled, baselines)[3][0] is False
    # tip max above 0.5 mm at trial 15 fails target 2
    sharp = good[:2] + [_run(GOOD_EPS, GOOD_RMS, GOOD_MAX[:-1] + [0.6], 0.001)]
    assert verdicts(sharp, baselines)[2][0] is False
    # a better feedback controller fails target 4; without baselines it is open
    better_feedback = {"pd_ilc": pd_ilc, "pd_feedback": [_run([0.001], [0.01], [0.02], 0.001)]}
    assert verdicts(good, better_feedback)[4][0] is False
    assert verdicts(good, {})[4][0] is None
    # a one-trial run (no learning) has no trial counts: target 1 fails, it does not crash
    assert verdicts(pd_feedback, {})[1][0] is False
    # without per-trial tip errors or noise floor, targets 2 and 3 cannot be judged
    bare = [{"eps": GOOD_EPS}]
    assert verdicts(bare, baselines)[2][0] is None and verdicts(bare, baselines)[3][0] is None


def test_a_trial_outside_the_rigs_joint_range_is_recorded_and_fails_target_3():
    low, high = rig_joint_range()
    manager = yaml.safe_load(RIG_PARAMETERS.read_text())["trial_manager"]["ros__parameters"]
    assert low.tolist() == manager["joint_lower_limits"] and high.tolist() == manager["joint_upper_limits"]
    params = ScaraParams()
    reference = np.tile(np.asarray(HOME_POSE), (20, 1))
    inside, outside = reference.copy(), reference.copy()
    outside[7, 0] = high[0] + 1e-3  # one sample of joint 1 just beyond the range
    records = trial_records([inside, outside, inside], reference, params, np.full(4, 1e-4), 1.0)
    assert records["range_exit_per_trial"] == [False, True, False]
    good = [_run(GOOD_EPS, GOOD_RMS, GOOD_MAX, floor=0.001) for _ in range(3)]
    baselines = {}
    for run in good:
        run["range_exit_per_trial"] = [False] * len(GOOD_EPS)
    assert verdicts(good, baselines)[3][0] is True
    good[1]["range_exit_per_trial"][3] = True  # eps 0.07 there: not wild by eps, aborted on a rig
    assert run_figures(good[1])["range_exits"] == 1
    verdict = verdicts(good, baselines)[3]
    assert verdict[0] is False and "1 trials outside the rig's joint range" in verdict[1]


def test_tables_render():
    results = {("aimole", "default", "reach", s): _run(GOOD_EPS, GOOD_RMS, GOOD_MAX, 0.001)
               for s in range(2)}
    results.update({("aimole", f"held-out {s}", "random motion", s):
                    _run([1.0] * 15, [5.0] * 15, [9.0] * 15, 0.001) for s in (1000, 1001)})
    groups = group_runs(results, lambda v, r: family.family_group(v) or r)
    assert set(groups) == {"reach", "held-out family"}
    table = targets_table(groups, {"aimole": "AI-MOLE"})
    assert "| AI-MOLE | reach | 2 | 3 / 3 | 6 / 6 | 8 / 8 |" in table
    assert "| AI-MOLE | held-out family | 2 | never / never |" in table
    lines = verdict_table(groups, "aimole", "AI-MOLE").splitlines()
    assert lines[0] == "| AI-MOLE: target | reach | held-out family | all |"
    assert lines[2].startswith("| 1:") and "PASS" in lines[2] and lines[2].endswith("| FAIL |")


def test_a_family_s_learning_curves_fill_a_grid_not_one_column(tmp_path):
    import matplotlib.image

    from learning import PANELS_PER_ROW, plot_curves

    members = [f"held-out {1000 + k}" for k in range(6)]
    results = {("aimole", member, "random motion", k): {"eps": [1.0, 0.5, 0.1]}
               for k, member in enumerate(members)}
    path = tmp_path / "curves.png"
    plot_curves(results, members, ["aimole"], ["random motion"], path)
    height, width = matplotlib.image.imread(path).shape[:2]
    # 6 panels in rows of 4: two rows of 3.6 in, four columns of 5 in, at 100 dpi
    assert (height, width) == (720, 5 * PANELS_PER_ROW * 100) and PANELS_PER_ROW == 4
    fixed = {("aimole", "default", reference, 0): {"eps": [1.0, 0.5]} for reference in ("a", "b", "c")}
    plot_curves(fixed, ["default"], ["aimole"], ["a", "b", "c"], path)
    assert matplotlib.image.imread(path).shape[:2] == (360, 1500)  # one row per variant
