"""The report's "Did the search find a signal?" section: the GP's diagnostics of the search
(:meth:`bocurriculum.search.CurriculumBO.diagnostics`), where the pick came from, and the
pick's confirmed value beside the mean of every confirmed candidate."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from bocurriculum.artefacts import SearchPick
from bocurriculum.report.labels import SCHEME_LABELS
from bocurriculum.report.tables import Table


def signal_sentences(best: SearchPick, baselines: Mapping[str, Sequence[int]]
                     ) -> list[str]:
    """Plain sentences about what the search found.

    Args:
        best: the study's ``search/best.json`` (its diagnostics None where the search ran
            before the GP reported them).
        baselines: changepoints of the study's fixed curricula by scheme (e.g. ``manual``).
    """
    out: list[str] = []
    diag = best.diagnostics
    if not diag:
        out.append("This search ran before the GP reported its diagnostics: rerun the study "
                   "with this version to test for a signal.")
    elif "test" not in diag:
        out.append("This search's diagnostics predate the calibrated test for a curriculum "
                   "effect (its likelihood-ratio test rejected 11-15% of no-effect datasets "
                   "at a nominal 5%): its p-value is not shown; rerun the study with this "
                   "version to test for a signal.")
    else:
        out.append(_test_sentence(diag))
    if diag and diag.get("at_bound"):
        out.append("Hyperparameters fitted at a bound of their range: "
                   f"{', '.join(diag['at_bound'])}"
                   + (" (the output scale's floor: the GP found no variation; its signal sd "
                      "is a limit, not an estimate)."
                      if any(b.startswith("constant_value=lower") for b in diag["at_bound"])
                      else "."))
    point = [int(v) for v in best.point]
    warm = [[int(v) for v in p] for p in best.warmup]
    if point and point in warm:
        out.append(f"The pick {point} is warm-up point {warm.index(point) + 1} of "
                   f"{len(warm)}, not a point the GP proposed.")
    elif point and best.phase == "warmup":
        out.append(f"The pick {point} is a warm-up point, not a point the GP proposed.")
    for scheme, cps in baselines.items():
        if point and [int(v) for v in cps] == point:
            out.append(f"The pick {point} is the {SCHEME_LABELS.get(scheme, scheme)}'s "
                       "curriculum itself: BO's line in the figures is that curriculum's.")
    confirmed = [c for c in best.confirmed if c.get("mean") is not None]
    if len(confirmed) > 1 and best.objective is not None:
        pooled = sum(c["mean"] for c in confirmed) / len(confirmed)
        out.append(
            f"The pick's confirmed mean is {best.objective:.1f}, the best of "
            f"{len(confirmed)} confirmed candidates whose mean is {pooled:.1f}: a best of "
            f"{len(confirmed)} overstates its candidate (the winner's curse), so the fresh "
            "seeds of the final comparison, not this value, measure the pick.")
    return out


def _fmt(value: Any, digits: str = ".3g") -> str:
    return "–" if value is None else f"{value:{digits}}"


def _test_sentence(diag: Mapping[str, Any]) -> str:
    """What the test for a curriculum effect found, and what it could have missed."""
    power = (f" At this design the test detects an effect of sd {_fmt(diag['detectable_sd'])} "
             f"with 80% power; against an effect of sd {_fmt(diag['power_effect_sd'])} (a "
             f"quarter of one run's noise sd) its power is {_fmt(diag['power'], '.0%')}.")
    df = diag.get("df") or [None, None]
    if diag["p_value"] is None:
        return ("No test for a curriculum effect was possible: once the points and the "
                "seeds are fitted no degree of freedom is left to measure the noise (every "
                "point needs runs on seeds it shares with other points, e.g. search.seeds >= "
                "2), and no noise was given.")
    name = (f"F test of point x seed, F({df[0]}, {df[1]}) = {_fmt(diag['statistic'])}"
            if diag["test"] == "F" else
            f"chi-square test with the given noise, chi2({df[0]}) = {_fmt(diag['statistic'])}")
    if diag["flat"] and diag.get("statistic") is None and diag.get("effect_sd_upper") == 0:
        return (f"**Every told run scored the same value** ({name.split(',')[0]}: no variation "
                "between points, seeds or runs), so these runs hold no curriculum effect and "
                "no noise; a budget this small shows nothing about the curricula (p = 1), "
                "and without noise the test's power means nothing either.")
    if diag["flat"]:
        return (f"**No curriculum effect larger than sd {_fmt(diag['effect_sd_upper'])} over "
                f"the searched points was detectable at this budget** ({name}, p = "
                f"{diag['p_value']:.3g} >= 0.05; {_fmt(diag['effect_sd_upper'])} is the "
                f"one-sided 95% upper bound on the sd of the told points' true means). This "
                "is not evidence of no effect: smaller effects may exist and this search could "
                "not see them, so the pick is not shown better than the other points." + power)
    return (f"The search found a signal: a curriculum effect is detected in this space "
            f"({name}, p = {diag['p_value']:.3g}; the told points' true means vary with an "
            f"estimated sd of {_fmt(diag['effect_sd'])}). Whether the pick beats the "
            "baselines on fresh seeds is what the comparison over training seeds tests." + power)


def diagnostics_table(diag: Mapping[str, Any]) -> Table:
    """The diagnostics of the GP that ranked the search's trials, as a table."""
    signal = f"{diag['signal_sd']:.4g}"
    if diag.get("signal_sd_at_bound"):
        signal = f"<= {signal} (at the output scale's floor: a limit, not an estimate)"
    rows = [
        ("signal sd of the GP (curriculum function)", signal),
        ("seed sd (offset shared by all curricula)", f"{diag['seed_sd']:.4g}"),
        ("noise sd (one run)", f"{diag['noise_sd']:.4g} ({diag['noise_source']})"),
        ("posterior mean range over the told points", f"{diag['posterior_range']:.4g}"),
        ("observations", str(diag["n_observations"])),
    ]
    if "test" in diag:
        df = diag.get("df") or [None, None]
        rows += [
            ("test for a curriculum effect", f"{diag['test']} (df {df[0]}, {df[1]})"),
            ("statistic, p-value", f"{_fmt(diag['statistic'])}, {_fmt(diag['p_value'])}"),
            ("flat (p >= 0.05)", "untested" if diag["flat"] is None
             else ("yes" if diag["flat"] else "no")),
            ("effect sd over the told points: estimate, 95% upper bound",
             f"{_fmt(diag['effect_sd'], '.4g')}, <= {_fmt(diag['effect_sd_upper'], '.4g')}"),
            ("effect sd detected with 80% power", _fmt(diag["detectable_sd"], ".4g")),
            (f"power against an effect sd of {_fmt(diag['power_effect_sd'], '.4g')}",
             _fmt(diag["power"], ".0%")),
        ]
    rows += [
        ("at a bound", ", ".join(diag["at_bound"]) or "none"),
        ("fit warnings", str(len(diag.get("warnings", [])))),
    ]
    return Table(("GP diagnostic", "value"), tuple(rows),
                 "The GP told every done warm-up and BO run (objective units). The test: the "
                 "F test of the point x seed linear model against seeds alone, exact for "
                 "normal noise in any design; the bound by the modified large-sample method "
                 "(docs/search.md).")
