"""Racing the confirmation's candidates against an incumbent (bocurriculum.study.race): a
candidate resolved worse is dropped, the rounds stop when one is left or the seeds run out,
a resumed race trains nothing again, and a point trained on a seed in another phase is
reused."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parents[1] / "search"))
from search_tasks import InlineExecutor

from bocurriculum.search import Journal
from bocurriculum.search.loop import run_confirmation
from bocurriculum.study.race import DROP_LEVEL, judge, race

INC, GOOD, BAD, CLOSE = [5, 6, 7], [1, 2, 3], [8, 9, 10], [2, 3, 4]
MEANS = {tuple(INC): 500.0, tuple(GOOD): 520.0, tuple(BAD): 400.0, tuple(CLOSE): 515.0}
SEEDS = list(range(2, 10))


def value(point, seed):
    luck = {2: 30.0, 3: -20.0, 4: 10.0, 5: -5.0, 6: 25.0, 7: -15.0, 8: 0.0, 9: 5.0}[seed]
    wobble = ((sum(point) * 7 + seed * 13) % 11 - 5) * 0.5  # a little noise of its own
    return MEANS[tuple(point)] + luck + wobble


def run_race(journal, candidates, phases=("confirm", "race"), calls=None):
    def objective(point, trial_id, seed, attempt):
        if calls is not None:
            calls.append((tuple(point), seed))
        return {"objective": value(point, seed)}

    def run_round(points, seeds, phase):
        return run_confirmation(objective, journal, InlineExecutor(1), points, seeds,
                                phase=phase, by_seeds=phase.endswith("race"), progress=False)

    return race(run_round, journal, candidates, INC, SEEDS, (2, 4, 8), phases,
                ("confirm", "race", "random-confirm", "random-race"))


def test_a_candidate_resolved_worse_is_dropped_and_the_race_stops(tmp_path):
    calls = []
    with Journal(tmp_path / "j.sqlite") as journal:
        rec = run_race(journal, [BAD, GOOD], calls=calls)
    assert rec["rounds"][0]["dropped"][0]["point"] == BAD  # 100 below on both seeds
    assert rec["rounds"][0]["dropped"][0]["p"] < DROP_LEVEL
    assert len(rec["rounds"]) == 1 and rec["pick"] == GOOD  # one candidate left: stop
    assert rec["difference"] == pytest.approx(20.0, abs=3) and rec["n"] == 2
    assert sorted(set(calls)) == sorted({(tuple(p), s) for p in (BAD, GOOD, INC) for s in (2, 3)})


def test_close_candidates_race_to_the_cap_and_a_resume_trains_nothing(tmp_path):
    calls = []
    with Journal(tmp_path / "j.sqlite") as journal:
        rec = run_race(journal, [CLOSE, GOOD], calls=calls)
        assert [r["seeds"] for r in rec["rounds"]] == [2, 4, 8]
        assert all(not r["dropped"] for r in rec["rounds"])
        assert rec["pick"] == GOOD and rec["n"] == 8  # +20 against +15 on 8 common seeds
        assert len(calls) == 3 * 8  # 2 candidates and the incumbent, every seed once
        again = []
        assert run_race(journal, [CLOSE, GOOD], calls=again) == rec and again == []
        # random search's race: its incumbent and GOOD were trained already, on every seed
        more = []
        random = run_race(journal, [GOOD, BAD], phases=("random-confirm", "random-race"),
                          calls=more)
    assert random["pick"] == GOOD
    assert {p for p, _ in more} == {tuple(BAD)}  # only the new point trained


def test_judge_keeps_what_it_cannot_resolve():
    inc = tuple(INC)
    scores = {inc: {2: 500.0, 3: 510.0}, (1,): {2: 495.0, 3: 515.0}, (2,): {2: 300.0}}
    kept, dropped = judge(scores, inc, [(1,), (2,), inc])
    assert kept == [(1,), (2,), inc] and dropped == []  # one shared seed: no verdict


def test_the_drop_rule_wrongly_drops_an_equal_candidate_at_a_measured_rate():
    """2,000 races of a candidate exactly as good as the incumbent (normal per-seed values,
    seed luck shared), rounds of 2 then 4 seeds: the rule drops it in about the two rounds'
    10% each; measured, it stays at most 20% (it only selects: the final comparison has its
    own error control)."""
    import numpy as np

    rng = np.random.default_rng(8)
    inc, cand = (0,), (1,)
    dropped = 0
    for _ in range(2000):
        luck = rng.normal(0, 60, 4)
        scores = {inc: {s: 500 + luck[s] + rng.normal(0, 40) for s in range(4)},
                  cand: {s: 500 + luck[s] + rng.normal(0, 40) for s in range(4)}}
        first = {k: {s: v[s] for s in (0, 1)} for k, v in scores.items()}
        kept, _ = judge(first, inc, [cand])
        if kept:
            kept, _ = judge(scores, inc, kept)
        dropped += not kept
    assert 0.10 <= dropped / 2000 <= 0.20, dropped / 2000
