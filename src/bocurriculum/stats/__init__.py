"""The package's statistics, in one place: every verdict of a study and every interval of its
report is computed here, from plain numbers (seed -> score mappings, score matrices), with no
knowledge of studies, schemes' labels or files.

- :mod:`.paired`: two schemes compared over the training seeds they share, paired by seed
  (:func:`compare`: the median with the sign test's distribution-free interval, or the
  mean with Student's t; unpaired, Welch), a paired probability of improvement, and a family
  of comparisons with one primary and the others Holm-adjusted (:func:`compare_family`,
  :func:`holm`). The verdicts of a study rest on these.
- :mod:`.power`: planning seeds: the exact power of those comparisons
  (:func:`resolving_power`), the smallest difference ``n`` seeds resolve
  (:func:`detectable_difference`), the seeds a difference needs (:func:`seeds_to_detect`,
  :func:`seeds_range`) and the sd of per-seed differences measured so far
  (:func:`difference_sd`).
- :mod:`.sequential`: adding paired seeds in rounds with alpha spending
  (:func:`sequential_compare`, its boundaries and rounds).
- :mod:`.runs`: run-level statistics over training seeds after Agarwal et al. (2021): mean
  and IQM (:func:`aggregate`), probability of improvement, the paired run difference,
  performance profiles and sample-efficiency curves, with stratified-bootstrap intervals
  (:class:`Interval`, :class:`Band`).
- :mod:`.bootstrap`: the percentile bootstraps: of a mean and of a paired difference over
  test episodes (:func:`bootstrap_mean`, :func:`paired_bootstrap`) and the stratified one of
  :mod:`.runs`. Every bootstrap is seeded; NumPy's global generator is never used.

The report (:mod:`bocurriculum.report`) only words and draws what these return. This room
stands on the package's bottom layer (``scripts/layers.py``): it imports nothing of the
package, and SciPy only inside the functions that need it.
"""

from bocurriculum.stats.bootstrap import CONFIDENCE, MIN_PAIRS, bootstrap_mean, paired_bootstrap
from bocurriculum.stats.paired import (
    ESTIMANDS,
    LEVEL,
    MIN_COVERAGE,
    Comparison,
    compare,
    compare_family,
    holm,
    sign_interval_index,
)
from bocurriculum.stats.power import (
    DEFAULT_DIFFERENCE_SD,
    POWER,
    detectable_difference,
    difference_sd,
    resolving_power,
    sd_interval,
    seeds_range,
    seeds_to_detect,
)
from bocurriculum.stats.runs import (
    IQM_CUT,
    KINDS,
    Band,
    Interval,
    aggregate,
    comparison_rows,
    paired_run_difference,
    performance_profiles,
    probability_of_improvement,
    run_scores,
    sample_efficiency,
    verdict,
    verdict_probability,
)
from bocurriculum.stats.sequential import (
    ALPHA,
    SPENDINGS,
    Look,
    SequentialResult,
    rounds_between,
    sequential_compare,
    sign_boundaries,
    sign_error,
    spent,
    t_boundaries,
)

__all__ = [
    "ALPHA", "CONFIDENCE", "DEFAULT_DIFFERENCE_SD", "ESTIMANDS", "IQM_CUT", "KINDS", "LEVEL",
    "MIN_COVERAGE", "MIN_PAIRS", "POWER", "SPENDINGS",
    "Band", "Comparison", "Interval", "Look", "SequentialResult",
    "aggregate", "bootstrap_mean", "compare", "compare_family", "comparison_rows",
    "detectable_difference", "difference_sd", "holm", "paired_bootstrap",
    "paired_run_difference", "performance_profiles", "probability_of_improvement",
    "resolving_power", "rounds_between", "run_scores", "sample_efficiency", "sd_interval",
    "seeds_range", "seeds_to_detect", "sequential_compare", "sign_boundaries", "sign_error",
    "sign_interval_index", "spent", "t_boundaries", "verdict", "verdict_probability",
]
