"""The report's "Did the search find a signal?" section: the GP's diagnostics of the search
(:meth:`bocurriculum.search.CurriculumBO.diagnostics`), where the pick came from, and the
pick's confirmed value beside the mean of every confirmed candidate."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from bocurriculum.report.labels import SCHEME_LABELS
from bocurriculum.report.tables import Table


def signal_sentences(best: Mapping[str, Any], baselines: Mapping[str, Sequence[int]]
                     ) -> list[str]:
    """Plain sentences about what the search found.

    Args:
        best: the study's ``search/best.json``.
        baselines: changepoints of the study's fixed curricula by scheme (e.g. ``manual``).
    """
    out: list[str] = []
    diag = best.get("diagnostics")
    if not diag:
        out.append("This search ran before the GP reported its diagnostics: rerun the study "
                   "with this version to test for a signal.")
    elif diag.get("flat"):
        out.append(
            f"**No curriculum effect detected in this space at this budget** (likelihood-ratio "
            f"test of no curriculum function: p = {diag['p_value']:.3g} >= 0.05; the GP's "
            f"posterior mean varies by {diag['posterior_range']:.3g} over the told points, "
            f"against a noise sd of {diag['noise_sd']:.3g} per run). The pick is therefore no "
            "better than any point of the space, by what the search measured.")
    else:
        out.append(
            f"The search found a signal: a curriculum effect is detected in this space "
            f"(likelihood-ratio test: p = {diag['p_value']:.3g}); the GP's posterior mean "
            f"varies by {diag['posterior_range']:.3g} over the told points, against a noise sd "
            f"of {diag['noise_sd']:.3g} per run. Whether the pick beats the baselines on fresh "
            "seeds is what the comparison over training seeds tests.")
    if diag and diag.get("at_bound"):
        out.append("Hyperparameters fitted at a bound of their range: "
                   f"{', '.join(diag['at_bound'])}"
                   + (" (the output scale's floor: the model found no variation)."
                      if any(b.startswith("constant_value=lower") for b in diag["at_bound"])
                      else "."))
    point = [int(v) for v in best.get("point", [])]
    warm = [[int(v) for v in p] for p in best.get("warmup", [])]
    if point and point in warm:
        out.append(f"The pick {point} is warm-up point {warm.index(point) + 1} of "
                   f"{len(warm)}, not a point the GP proposed.")
    elif point and best.get("phase") == "warmup":
        out.append(f"The pick {point} is a warm-up point, not a point the GP proposed.")
    for scheme, cps in baselines.items():
        if point and [int(v) for v in cps] == point:
            out.append(f"The pick {point} is the {SCHEME_LABELS.get(scheme, scheme)}'s "
                       "curriculum itself: BO's line in the figures is that curriculum's.")
    confirmed = [c for c in best.get("confirmed", []) if c.get("mean") is not None]
    if len(confirmed) > 1 and best.get("objective") is not None:
        pooled = sum(c["mean"] for c in confirmed) / len(confirmed)
        out.append(
            f"The pick's confirmed mean is {best['objective']:.1f}, the best of "
            f"{len(confirmed)} confirmed candidates whose mean is {pooled:.1f}: a best of "
            f"{len(confirmed)} overstates its candidate (the winner's curse), so the fresh "
            "seeds of the final comparison, not this value, measure the pick.")
    return out


def diagnostics_table(diag: Mapping[str, Any]) -> Table:
    """The diagnostics of the GP that ranked the search's trials, as a table."""
    rows = [
        ("signal sd (curriculum function)", f"{diag['signal_sd']:.4g}"),
        ("seed sd (offset shared by all curricula)", f"{diag['seed_sd']:.4g}"),
        ("noise sd (one run)", f"{diag['noise_sd']:.4g} ({diag['noise_source']})"),
        ("posterior mean range over the told points", f"{diag['posterior_range']:.4g}"),
        ("observations", str(diag["n_observations"])),
        ("log likelihood: model / without curriculum",
         f"{diag['log_likelihood']:.2f} / {diag['null_log_likelihood']:.2f}"),
        ("LR statistic, p-value", f"{diag['lr_statistic']:.3g}, {diag['p_value']:.3g}"),
        ("flat (p >= 0.05)", "yes" if diag["flat"] else "no"),
        ("at a bound", ", ".join(diag["at_bound"]) or "none"),
        ("fit warnings", str(len(diag.get("warnings", [])))),
    ]
    return Table(("GP diagnostic", "value"), tuple(rows),
                 "The GP told every done warm-up and BO run (objective units). The test: "
                 "likelihood ratio against the same model without the curriculum function, "
                 "p from the 50:50 mixture of chi-square 0 and 1 (docs/search.md).")
