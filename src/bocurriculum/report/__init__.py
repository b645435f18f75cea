"""Tables and figures of a study (the only part of the package that imports matplotlib).

:func:`build_report` turns a study directory into ``report.md``, ``report.html`` and
``figures/*.png``. :mod:`.study` reads a study directory, :mod:`.tables` builds the tables
(and the paired differences of one network per scheme), :mod:`.figures` draws the figures,
:mod:`.labels` names schemes and sets; all but :mod:`.build` and :mod:`.study` are pure
functions of data. The numbers (verdicts, bootstrap intervals, run-level aggregates) come
from :mod:`bocurriculum.stats`; the report only words and draws them. An env family adds its own tables and figures through its report hook
(CarRacing's Table I and track figure: ``bocurriculum.report.carracing``).
"""

from bocurriculum.report.build import build_report
from bocurriculum.report.figures import (
    plot_bo_progress,
    plot_buckets,
    plot_posterior,
    plot_training_rewards,
    plot_validation,
)
from bocurriculum.report.study import StudyResults, load_study, posterior_arrays, posterior_pairs
from bocurriculum.report.tables import (
    PairedDifference,
    Table,
    bootstrap_mean,
    ordering_statement,
    paired_bootstrap,
    paired_differences,
    table2,
    trials_table,
)

__all__ = [
    "PairedDifference",
    "StudyResults",
    "Table",
    "bootstrap_mean",
    "build_report",
    "load_study",
    "ordering_statement",
    "paired_bootstrap",
    "paired_differences",
    "plot_bo_progress",
    "plot_buckets",
    "plot_posterior",
    "plot_training_rewards",
    "plot_validation",
    "posterior_arrays",
    "posterior_pairs",
    "table2",
    "trials_table",
]
