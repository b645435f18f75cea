"""Tables and figures of a study (the only part of the package that imports matplotlib).

:func:`build_report` turns a study directory into ``report.md``, ``report.html`` and
``figures/*.png``; :mod:`.tables` holds the pure table and statistics functions,
:mod:`.figures` the plotting functions, :mod:`.study` the reading of a study directory.
"""

from bocurriculum.report.build import build_report
from bocurriculum.report.figures import (
    plot_bo_progress,
    plot_buckets,
    plot_posterior,
    plot_tracks,
    plot_training_rewards,
    plot_validation,
)
from bocurriculum.report.study import Study, load_study, posterior_arrays, posterior_pairs
from bocurriculum.report.tables import (
    PairedDifference,
    Table,
    bootstrap_mean,
    ordering_statement,
    paired_bootstrap,
    paired_differences,
    table1,
    table2,
    trials_table,
)

__all__ = [
    "PairedDifference",
    "Study",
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
    "plot_tracks",
    "plot_training_rewards",
    "plot_validation",
    "posterior_arrays",
    "posterior_pairs",
    "table1",
    "table2",
    "trials_table",
]
