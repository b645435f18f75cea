"""Bayesian optimisation of integer vectors (ask/tell) and the resumable search loop.

Knows nothing of RL: points in, scores out.
"""

from bocurriculum.search.journal import Journal, JournalConfigError, RunRecord, TrialRecord
from bocurriculum.search.loop import (
    SearchResult,
    distinct_top,
    fit_optimizer,
    rank_trials,
    run_confirmation,
    run_search,
    select_confirmed,
    trial_noise,
)
from bocurriculum.search.optimizer import BOConfig, CurriculumBO
from bocurriculum.search.posterior import PosteriorGrid, posterior_grid
from bocurriculum.search.space import is_feasible, to_feasible, validate_bounds, warmup_points

__all__ = [
    "BOConfig",
    "CurriculumBO",
    "Journal",
    "JournalConfigError",
    "PosteriorGrid",
    "RunRecord",
    "SearchResult",
    "TrialRecord",
    "distinct_top",
    "fit_optimizer",
    "is_feasible",
    "posterior_grid",
    "rank_trials",
    "run_confirmation",
    "run_search",
    "select_confirmed",
    "to_feasible",
    "trial_noise",
    "validate_bounds",
    "warmup_points",
]
