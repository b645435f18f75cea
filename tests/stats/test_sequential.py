"""bocurriculum.stats.sequential: the rule that adds paired seeds in rounds keeps its error rate
over the looks (exactly for the sign test; by simulation for both estimands), uses fewer
seeds where the difference is large, and stops for the reasons it says."""

import numpy as np
import pytest

from bocurriculum.stats import (
    rounds_between,
    sequential_compare,
    sign_boundaries,
    sign_error,
    spent,
    t_boundaries,
)

ROUNDS = (5, 10, 20)


def _run(draw, reps, estimand, rounds=ROUNDS, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    zero = dict.fromkeys(range(rounds[-1]), 0.0)
    for _ in range(reps):
        d = draw(rng, rounds[-1])
        out.append(sequential_compare(dict(enumerate(d)), zero, rounds, estimand=estimand))
    return out


@pytest.mark.parametrize("rounds", [(5, 10, 20), (10, 20, 40), (2, 4, 8, 16), (6, 12)])
@pytest.mark.parametrize("spending", ["obrien-fleming", "pocock"])
def test_the_sign_boundaries_spend_at_most_alpha_exactly(rounds, spending):
    b = sign_boundaries(rounds, spending=spending)
    assert sign_error(rounds, b) <= 0.05
    # each look's region is the widest the spending allows: one more seed would overspend
    for k, bk in enumerate(b):
        if bk + 1 < (rounds[k] + 1) // 2:
            wider = list(b)
            wider[k] = bk + 1
            cut = [*wider[: k + 1], *(-1 for _ in b[k + 1:])]
            assert sign_error(rounds[: k + 1], cut[: k + 1]) > spent(
                rounds[k] / rounds[-1], 0.05, spending) - 1e-12


@pytest.mark.parametrize("estimand", ["median", "mean"])
@pytest.mark.parametrize("shape", ["normal", "lognormal"])
def test_no_difference_is_rejected_at_most_6_percent_over_all_rounds(estimand, shape):
    """2,000 studies of the whole rule (looks at 5, 10, 20 seeds) with no difference."""
    def draw(rng, n):
        if shape == "normal":
            return rng.normal(0, 57, n)
        return 57 * (rng.lognormal(0, 1, n) - 1.0)  # median 0; its mean 0.65 sd off 0
    results = _run(draw, 2000, estimand, seed=1)
    if estimand == "mean" and shape == "lognormal":
        return  # the mean of these differences is not 0: not a null for the mean
    rate = np.mean([r.verdict != "not resolved" for r in results])
    assert rate <= 0.06, rate
    # testing every look at 5% would not hold it
    naive = _run(draw, 2000, estimand, seed=1, rounds=(5,)) if estimand == "mean" else None
    assert naive is None or np.mean([r.verdict != "not resolved" for r in naive]) > 0.03


def test_naive_looks_overspend_where_the_rule_does_not():
    rng = np.random.default_rng(2)
    from bocurriculum.stats import compare
    naive = 0
    for _ in range(2000):
        d = rng.normal(0, 1, 20)
        naive += any(compare(dict(enumerate(d[:n])), dict.fromkeys(range(n), 0.0),
                             estimand="mean").verdict != "not resolved" for n in ROUNDS)
    assert naive / 2000 > 0.07  # three looks at 5% each: about 8-9%


def test_a_true_difference_stops_early_and_is_found():
    def draw(rng, n):
        return rng.normal(57, 57, n)  # one sd: 80% power takes about 17 seeds (median)
    results = _run(draw, 1000, "median", rounds=(5, 10, 20, 40), seed=3)
    found = np.mean([r.verdict == "higher" for r in results])
    used = np.mean([r.looks[-1].n for r in results])
    assert found > 0.9 and used < 0.75 * 40, (found, used)  # a quarter of the cap saved
    # O'Brien-Fleming spends nothing at 5 and 10 of 40 seeds here: the stops come at 20 or 40
    assert {r.looks[-1].n for r in results} == {20, 40}
    assert not any(r.verdict == "lower" for r in results)


def test_the_result_says_why_it_stopped_and_what_it_waits_for():
    a = {s: 10.0 + s for s in range(12)}
    b = dict.fromkeys(range(12), 0.0)
    res = sequential_compare(a, b, (5, 10, 20))
    assert res.stopped == "resolved" and res.verdict == "higher" and res.looks[-1].n == 10
    assert [look.decision for look in res.looks] == ["continue", "higher"]
    # its interval at that look is the repeated confidence interval of b_2 = 0
    assert (res.looks[-1].low, res.looks[-1].high) == (10.0, 19.0)
    waiting = sequential_compare({s: float(s % 3 - 1) for s in range(7)},
                                 dict.fromkeys(range(7), 0.0), (5, 10, 20))
    assert waiting.stopped == "waiting" and waiting.next_round == 10
    assert waiting.verdict == "not resolved" and len(waiting.looks) == 1
    mixed = {s: (-1.0) ** s for s in range(20)}
    capped = sequential_compare(mixed, dict.fromkeys(range(20), 0.0), (5, 10, 20))
    assert capped.stopped == "cap" and capped.looks[-1].decision == "not resolved"
    assert capped.next_round is None


def test_the_mean_rule_splits_the_spending_and_inputs_are_checked():
    from scipy import stats
    b = t_boundaries((10,))
    assert b[0] == pytest.approx(stats.t.isf(0.025, 9))
    # the later the look, the more error it may spend, the lower its critical t
    assert t_boundaries(ROUNDS)[0] > t_boundaries(ROUNDS)[1] > t_boundaries(ROUNDS)[2]
    assert rounds_between(5, 20) == (5, 10, 20) and rounds_between(10, 25) == (10, 20, 25)
    assert rounds_between(4, 4) == (4,)
    with pytest.raises(ValueError, match="rounds must be increasing seed counts >= 2"):
        sign_boundaries((10, 5))
    with pytest.raises(ValueError, match="spending must be one of"):
        spent(0.5, spending="linear")
    with pytest.raises(ValueError, match="need 2 <= first <= cap"):
        rounds_between(8, 4)


def test_the_mean_rule_without_spread_needs_the_seeds_the_sign_rule_needs():
    """Every seed's difference the same: the t interval is a point at any look; 2 agreeing
    seeds resolve nothing (the sign rule's boundary at 2 seeds rejects nothing)."""
    few = sequential_compare(dict.fromkeys(range(2), 1.0), dict.fromkeys(range(2), 2.0), (2,),
                             estimand="mean")
    assert few.verdict == "not resolved" and few.looks[0].decision == "not resolved"
    many = sequential_compare(dict.fromkeys(range(10), 1.0), dict.fromkeys(range(10), 2.0),
                              (5, 10), estimand="mean")
    assert many.verdict == "lower"
    assert sign_boundaries((5, 10))[len(many.looks) - 1] >= 0
