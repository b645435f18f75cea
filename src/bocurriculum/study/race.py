"""Racing the search's candidates against an incumbent (``search.race_seeds``).

The confirmation retrains the search's distinct top candidates with fresh seeds. Raced,
they are trained beside an **incumbent** (``search.incumbent``, by default the manual
curriculum as a point of the search space) on common fresh seeds, in rounds of seeds
(``search.confirm_seeds``, then doubling up to ``search.race_seeds``): after each round a
candidate whose paired difference from the incumbent is resolved negative is dropped (paired
t on the seeds so far, one-sided, at :data:`DROP_LEVEL`), and the rounds stop when at most
one candidate is left or the seeds are used up (SMAC's intensification, with a statistical
rule). The pick is the surviving candidate with the highest mean paired difference from the
incumbent (all of them if none survived). Only selection depends on this rule: the final
comparison tests the pick on fresh seeds with its own error control.

A run of one point and one seed is the same run whatever phase trained it, so a point
already trained on a round's seed (the BO race's incumbent, when random search races after
it) is not trained again. The rounds depend only on the results, so a resumed race takes
the same rounds; every round's trials are journal trials (phase ``confirm`` or
``random-confirm`` for the first, ``race`` or ``random-race`` for the later ones).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

DROP_LEVEL = 0.10
"""One-sided level at which a candidate resolved worse than the incumbent is dropped."""
PHASES = ("confirm", "race", "random-confirm", "random-race")
"""The journal phases whose runs a race counts (BO's race, then random search's)."""


def _key(point: Sequence[int]) -> tuple[int, ...]:
    return tuple(int(v) for v in point)


def pooled_scores(journal, phases: Sequence[str], skip: tuple[str, tuple[int, ...]] | None = None
                  ) -> dict[tuple[int, ...], dict[int, float]]:
    """``{point: {seed: value}}`` of the done runs of ``phases`` (a trial of ``skip`` =
    ``(phase, seeds)`` left out)."""
    out: dict[tuple[int, ...], dict[int, float]] = {}
    for phase in phases:
        for t in journal.trials(phase=phase):
            if skip is not None and (t.phase, tuple(t.seeds)) == skip:
                continue
            for r in t.runs:
                if r.status == "done" and r.value is not None:
                    out.setdefault(_key(t.point), {})[int(r.seed)] = float(r.value)
    return out


def judge(scores: dict[tuple[int, ...], dict[int, float]], incumbent: tuple[int, ...],
          alive: Sequence[tuple[int, ...]]) -> tuple[list[tuple[int, ...]], list[dict]]:
    """The candidates kept after a round and the ones dropped (with their paired mean
    difference from the incumbent and its one-sided p)."""
    from bocurriculum.stats import compare

    kept, dropped = [], []
    inc = scores.get(incumbent, {})
    for c in alive:
        mine = scores.get(c, {})
        shared = sorted(set(mine) & set(inc))
        if c == incumbent or len(shared) < 2:
            kept.append(c)
            continue
        cmp = compare({s: mine[s] for s in shared}, {s: inc[s] for s in shared},
                      estimand="mean")
        one_sided = cmp.p_value / 2 if cmp.difference < 0 else 1 - cmp.p_value / 2
        if one_sided < DROP_LEVEL:
            dropped.append({"point": list(c), "difference": cmp.difference, "p": one_sided,
                            "seeds": len(shared)})
        else:
            kept.append(c)
    return kept, dropped


def mean_difference(scores, incumbent, c) -> tuple[float, int]:
    inc, mine = scores.get(incumbent, {}), scores.get(c, {})
    shared = sorted(set(mine) & set(inc))
    if not shared:
        return float("-inf"), 0
    return sum(mine[s] - inc[s] for s in shared) / len(shared), len(shared)


def race(run_round, journal, candidates: Sequence[Sequence[int]], incumbent: Sequence[int],
         seeds: Sequence[int], rounds: Sequence[int], phases: tuple[str, str],
         pool_phases: Sequence[str]) -> dict[str, Any]:
    """Race ``candidates`` (best ranked first) against ``incumbent`` on ``seeds`` in
    ``rounds`` (cumulative seed counts). ``run_round(points, seeds, phase)`` trains ``points``
    on ``seeds`` as trials of ``phase`` (``phases``: the first round's, the later ones');
    ``pool_phases``: the phases whose runs count (a point trained on a seed in any of them is
    not trained again).

    Returns the race's record: ``incumbent``, ``rounds`` (each with its seeds, the
    candidates alive after it and those dropped), ``pick`` and ``difference`` (its mean paired
    difference from the incumbent, over ``n`` seeds)."""
    order = [_key(c) for c in candidates]
    inc = _key(incumbent)
    alive = list(dict.fromkeys(order))
    record: dict[str, Any] = {"incumbent": list(inc), "rounds": [], "drop_level": DROP_LEVEL}
    prev = 0
    for k, n in enumerate(rounds):
        these = tuple(int(s) for s in seeds[prev:n])
        phase = phases[0] if k == 0 else phases[1]
        have = pooled_scores(journal, pool_phases, skip=(phase, these))
        points = [p for p in dict.fromkeys([*alive, inc])
                  if any(s not in have.get(p, {}) for s in these)]
        if points:
            run_round([list(p) for p in points], list(these), phase)
        scores = pooled_scores(journal, pool_phases)
        alive, dropped = judge(scores, inc, alive)
        record["rounds"].append({"seeds": n, "alive": [list(p) for p in alive],
                                 "dropped": dropped})
        prev = n
        if len([p for p in alive if p != inc]) <= 1:
            break
    scores = pooled_scores(journal, pool_phases)
    pool = [p for p in alive if p != inc] or [p for p in order if p != inc] or [inc]
    pick = max(pool, key=lambda p: (mean_difference(scores, inc, p)[0], -order.index(p)
                                    if p in order else 0))
    diff, count = mean_difference(scores, inc, pick)
    values = scores.get(pick, {})
    record.update(pick=list(pick), difference=diff, n=count,
                  mean=sum(values.values()) / len(values) if values else None,
                  survivors=[list(p) for p in alive if p != inc])
    return record
