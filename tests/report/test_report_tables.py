"""Tables of the report and the paired differences of one network per scheme (pure
functions)."""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from bocurriculum.curriculum import Curriculum
from bocurriculum.families import get_setting
from bocurriculum.families.carracing import episode_result
from bocurriculum.report.carracing import PAPER_TABLE1, table1, table1_rows
from bocurriculum.report.labels import set_role
from bocurriculum.report.tables import (
    PairedDifference,
    Table,
    ordering_statement,
    paired_bootstrap,
    paired_differences,
    set_label,
    table2,
    trials_table,
)
from bocurriculum.search.journal import RunRecord, TrialRecord


def _episodes(returns, seeds=None):
    seeds = seeds if seeds is not None else range(len(returns))
    return [episode_result(seed=s, turn_rate=0.51, obstacle_prob=0.09, episode_return=float(r),
                          length=1000, steps=1000, tiles_visited=200, tiles_total=300,
                          obstacles=10, collisions=1, grass_steps=100, lap_complete=False)
            for s, r in zip(seeds, returns)]


def test_paired_differences_pair_by_seed_not_position():
    a = _episodes([10, 20, 30], seeds=[1, 2, 3])
    b = _episodes([3, 2, 1], seeds=[3, 2, 1])  # same episodes, other order: diff 9, 18, 27
    c = _episodes([100, 0, 0, 0], seeds=[4, 1, 2, 3])  # episode 4 first, and unmatched
    diffs = paired_differences({("bo", "hard"): a, ("manual", "hard"): b,
                                ("default", "hard"): c}, n_boot=200)
    by = {(d.first, d.second): d for d in diffs}
    assert by[("bo", "manual")].mean_diff == pytest.approx(18.0)
    assert by[("bo", "manual")].n == 3
    assert by[("manual", "default")].n == 3  # episode 4 has no partner
    assert by[("manual", "default")].mean_diff == pytest.approx(2.0)  # b - 0 on seeds 1-3
    # The interval is the paired bootstrap of the seed-matched differences (9, 18, 27), not
    # of the episodes in list order (7, 18, 29 would have another spread).
    rng = np.random.default_rng([0, zlib.crc32(b"hard/bo-manual/episode_return")])
    matched = paired_bootstrap(np.array([10.0, 20, 30]), np.array([1.0, 2, 3]), 200, rng)
    assert (by[("bo", "manual")].lo, by[("bo", "manual")].hi) == matched[1:]
    again = paired_differences({("bo", "hard"): a, ("manual", "hard"): b}, n_boot=200)
    assert again[0] == by[("bo", "manual")]  # independent of the other comparisons


def _diff(first, second, mean, lo, hi):
    return PairedDifference("hard", first, second, "episode_return", 100, mean, lo, hi)


def test_ordering_statement_holds_only_when_both_intervals_lie_above_zero():
    holds = ordering_statement([_diff("bo", "manual", 30, 10, 50),
                                _diff("manual", "default", 80, 60, 100)])
    assert "BO ≥ manual > default holds for these networks" in holds
    assert "BO is higher beyond the interval" in holds and "manual > default holds" in holds
    assert "not resolved" not in holds and "does not hold" not in holds
    assert "a claim about these networks, not about curricula" in holds


@pytest.mark.parametrize("bm, md, why", [
    ((-30, -50, -10), (80, 60, 100), "manual is higher"),  # BO − manual below 0
    ((30, 10, 50), (-20, -40, -5), "default is higher"),  # manual − default below 0
    ((-30, -50, -10), (5, -5, 15), "manual is higher"),  # one below 0 beats one unresolved
])
def test_ordering_statement_does_not_hold_when_an_interval_lies_below_zero(bm, md, why):
    text = ordering_statement([_diff("bo", "manual", *bm), _diff("manual", "default", *md)])
    assert "BO ≥ manual > default does not hold for these networks" in text
    assert why in text and "holds for" not in text and "not resolved" not in text


@pytest.mark.parametrize("bm, md, why", [
    ((5, -3, 12), (80, 60, 100), "do not resolve the order"),  # BO − manual holds 0
    ((30, 10, 50), (5, -5, 15), "manual > default is not established"),  # manual − default
    ((0, -3, 3), (5, -5, 15), "the point estimates are equal"),  # both hold 0
])
def test_ordering_statement_is_not_resolved_when_an_interval_holds_zero(bm, md, why):
    text = ordering_statement([_diff("bo", "manual", *bm), _diff("manual", "default", *md)])
    assert ("BO ≥ manual > default is not resolved (an interval contains 0) for these "
            "networks") in text
    assert why in text and "does not hold" not in text


def test_an_interval_from_too_few_episodes_gives_no_verdict():
    """Below MIN_PAIRS paired episodes a bootstrap interval excludes 0 whenever every
    difference has the same sign (2 equal differences: a single point), which chance alone
    does too often: "not resolved", and the ordering with it."""
    from bocurriculum.stats import MIN_PAIRS

    few = PairedDifference("hard", "bo", "manual", "episode_return", 2, -3.0, -3.0, -3.0)
    assert not few.resolved
    assert few.verdict == f"not resolved (too few episodes: 2 paired, a verdict needs {MIN_PAIRS})"
    enough = PairedDifference("hard", "bo", "manual", "episode_return", MIN_PAIRS, -3.0, -4.0,
                              -2.0)
    assert enough.resolved and enough.verdict == "Manual curriculum higher"
    # an interval holding 0 says so, whatever the count
    assert _diff("bo", "manual", 1, -1, 3).verdict == "not resolved (CI contains 0)"
    small = [PairedDifference("hard", "bo", "manual", "episode_return", 4, 30, 10, 50),
             PairedDifference("hard", "manual", "default", "episode_return", 4, 80, 60, 100)]
    text = ordering_statement(small)
    assert "is not resolved (too few paired episodes) for these networks" in text
    assert "4 paired episodes are too few for a verdict" in text and "holds for" not in text


def test_ordering_statement_needs_both_comparisons():
    text = ordering_statement([_diff("manual", "default", 5, 1, 9)])
    assert "cannot be checked" in text and "BO − manual" in text
    other_set = ordering_statement([_diff("bo", "manual", 30, 10, 50),
                                    _diff("manual", "default", 80, 60, 100)], "easy")
    assert "cannot be checked" in other_set  # the intervals are of another set
    with_ref = ordering_statement([_diff("bo", "manual", 30, 10, 50),
                                   _diff("manual", "default", 80, 60, 100),
                                   _diff("bo", "default", 110, 90, 130)])
    assert "BO − default is +110.0 [+90.0, +130.0] over 100 episodes" in with_ref


def _summary(ret):
    return {"episodes": 40, "return_mean": ret, "return_std": 100.0, "collision_ratio": 0.1,
            "tiles_visited": 200.0, "grass_fraction": 0.2, "collisions": 1.0, "lap_rate": 0.1}


def test_table1_puts_paper_numbers_beside_ours():
    summary = {"bo": {"hard": _summary(500.0), "bucket1": _summary(1.0)},
               "default": {"easy": _summary(300.0), "hard": _summary(250.0),
                           "hard_stochastic": _summary(240.0)},
               "manual": {"hard": _summary(450.0)}}
    rows = table1_rows(summary, "both")
    order = [(r["scheme"], r["set"], r["source"]) for r in rows]
    assert order == [
        ("default", "easy", "this run"), ("default", "easy", "paper"),
        ("default", "hard", "this run"), ("default", "hard", "paper"),
        ("default", "hard_stochastic", "this run"),
        ("manual", "hard", "this run"), ("manual", "hard", "paper"),
        ("bo", "hard", "this run"), ("bo", "hard", "paper"),
    ]  # buckets are not in Table I
    # this run's rows carry the summaries given; each paper row is the paper's entry of its
    # (scheme, role), right below this run's row of the same scheme and set
    for r in rows:
        if r["source"] == "this run":
            s = summary[r["scheme"]][r["set"]]
            assert r["return_mean"] == s["return_mean"] and r["episodes"] == s["episodes"]
        else:
            ref = PAPER_TABLE1["both"][(r["scheme"], set_role(r["set"], "both"))]
            assert {k: r[k] for k in ref} == ref and r["episodes"] == 500
            before = rows[rows.index(r) - 1]
            assert (before["scheme"], before["set"], before["source"]) == (
                r["scheme"], r["set"], "this run")
    assert [r["return_mean"] for r in rows if r["scheme"] == "bo"] == [500.0, 696]
    assert rows[4]["return_mean"] == 240.0  # default hard_stochastic: ours, no paper row
    md = table1(summary, "both").to_markdown()
    paper_bo = "| BO curriculum | Hard | paper | 500 | 696 ± 113 | 0.133 | 248.0 | 0.032 | 1.088 |"
    assert paper_bo in md
    assert "Hard (stochastic policy)" in md
    # the appendix settings take their own reference table and set names
    kappa = table1_rows({"bo": {"kappa_hard": _summary(1.0)}}, "turn_rate")
    assert kappa[1]["return_mean"] == 793 and kappa[1]["collision_ratio"] is None


def test_table2_matches_the_paper_layout():
    setting = get_setting("both")
    t = table2({"manual": setting.manual_curriculum(1000),
                "bo": setting.curriculum((161, 418, 737))}, "both")
    assert t.rows[0] == ("[0.31, 0.05]", "0-197", "0-160", "0-197", "0-160")
    assert t.rows[-1] == ("[0.61, 0.11]", "775-1000", "737-1000", "775-1000", "737-1000")
    empty = table2({}, "both")  # no run yet: the paper's columns still show
    assert empty.rows[1][1:3] == ("–", "–") and empty.rows[1][3] == "198-395"
    small = table2({"bo": Curriculum.from_changepoints(
        [20, 50, 90], list(setting.stages), 120)}, "both")
    assert "scaled to 1000: [167, 417, 750]" in small.caption


def test_trials_table_lists_every_trial():
    def run(i, seed, status, value):
        return RunRecord(trial=i, seed=seed, status=status, attempts=1,
                         failures=int(status == "failed"), value=value, metrics={},
                         artefacts={}, started=0.0, finished=3.0, duration=3.0,
                         error="boom" if status == "failed" else None)

    def rec(i, phase, status, values, stderr=None):
        runs = tuple(run(i, sd, status, v) for sd, v in values.items())
        obj = None if status == "failed" else float(np.mean(list(values.values())))
        return TrialRecord(id=i, phase=phase, point=(20 + i, 50, 90), seeds=tuple(values),
                           status=status, objective=obj, stderr=stderr, runs=runs,
                           created=0.0, finished=3.0,
                           error="seed 0: boom" if status == "failed" else None)

    t = trials_table([rec(1, "warmup", "done", {0: 8.0, 1: 12.0}, stderr=2.0),
                      rec(2, "bo", "failed", {0: None}),
                      rec(3, "bo", "done", {0: 12.5}, stderr=0.0),
                      rec(4, "confirm", "done", {2: 11.0, 3: 13.0}, stderr=1.0)], best_id=4)
    assert [r[0] for r in t.rows] == ["1", "2", "3", "4"]
    assert t.rows[0][1:8] == ("warmup", "[21, 50, 90]", "0,1", "10.0 ± 2.0", "done", "6", "2")
    assert t.rows[3][1:5] == ("confirm", "[24, 50, 90]", "2,3", "12.0 ± 1.0")
    assert t.rows[3][-1] == "chosen" and t.rows[2][-1] == ""
    assert t.rows[1][4] == "–" and "boom" in t.rows[1][-1]
    assert t.headers[2] == "Changepoints"
    fractions = trials_table([rec(1, "warmup", "done", {0: 8.0})], space="fractions")
    assert fractions.headers[2].startswith("Point u (fractions space")


def test_table_rejects_ragged_rows_and_escapes():
    with pytest.raises(ValueError, match="2 cells but there are 3 columns"):
        Table(("a", "b", "c"), (("1", "2"),))
    t = Table(("a|b",), (("<x>",),), "cap")
    assert "a\\|b" in t.to_markdown() and "&lt;x&gt;" in t.to_html()


def test_set_labels():
    assert set_label("hard") == "Hard"
    assert set_label("hard_stochastic") == "Hard (stochastic policy)"
    assert set_label("bucket5") == "Level 5 [0.71, 0.13]"
    assert set_label("kappa_bucket2", "turn_rate") == "Level 2 [0.41, 0.00]"
    # the pipeline labels files bucketN for every setting: the setting decides the psi
    assert set_label("bucket2", "turn_rate") == "Level 2 [0.41, 0.00]"
    assert set_label("bucket5", "obstacles") == "Level 5 [0.31, 0.13]"


def test_timings_table_shows_how_full_the_training_slots_were():
    from bocurriculum.report.tables import timings_table

    plain = timings_table({"baselines": 100.0, "evaluation": 20.0})
    assert plain.headers == ("Step", "Seconds", "h:mm:ss")
    assert plain.rows[-1] == ("total", "120", "0:02:00")
    # baselines: 150 of 200 slot-seconds (2 slots x 100 s); evaluation trains nothing
    table = timings_table({"baselines": 100.0, "evaluation": 20.0},
                          {"baselines": (150.0, 200.0)})
    assert table.headers[-1] == "Training slots busy"
    assert [r[-1] for r in table.rows] == ["75%", "", "75%"]
    # baselines beside the search: a row of their own, not added to the total time
    side = timings_table({"baselines (beside the search)": 100.0, "search": 300.0},
                         {"baselines (beside the search)": (100.0, 100.0),
                          "search": (500.0, 600.0)},
                         {"baselines (beside the search)": "search"})
    assert [r[0] for r in side.rows] == ["baselines (beside the search)", "search", "total"]
    assert side.rows[-1] == ("total", "300", "0:05:00", "86%")  # 600 of 700 slot-seconds


def test_bucket_rows_give_each_schemes_mean_per_level_easiest_first():
    from bocurriculum.report.tables import bootstrap_mean, bucket_rows

    eps = {("manual", "bucket3"): _episodes([30, 50], seeds=[1, 2]),
           ("manual", "bucket1"): _episodes([10, 20, 30], seeds=[1, 2, 3]),
           ("default", "bucket1"): _episodes([-5, 5], seeds=[1, 2]),
           ("default", "hard"): _episodes([1000])}
    rows = bucket_rows(eps, n_boot=500)
    assert list(rows) == ["default", "manual"]  # the paper's order; no bucket sets: left out
    assert [(r[0], r[1], r[4]) for r in rows["manual"]] == [("bucket1", 20.0, 3),
                                                            ("bucket3", 40.0, 2)]
    assert [(r[0], r[1], r[4]) for r in rows["default"]] == [("bucket1", 0.0, 2)]
    for name, mean, lo, hi, _ in rows["manual"]:
        values = [r.episode_return for r in eps[("manual", name)]]
        assert (lo, hi) == bootstrap_mean(values, 500, np.random.default_rng(
            [0, zlib.crc32(f"{name}/manual".encode())]))[1:]
