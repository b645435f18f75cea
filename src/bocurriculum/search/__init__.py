"""Bayesian optimisation of integer vectors (ask/tell) and the resumable search loop.

Knows nothing of RL: points in, scores out.
"""

from bocurriculum.search.journal import Journal, JournalConfigError, TrialRecord
from bocurriculum.search.loop import SearchResult, run_search, select_best
from bocurriculum.search.optimizer import BOConfig, CurriculumBO, PosteriorGrid, posterior_grid
from bocurriculum.search.space import is_feasible, to_feasible, validate_bounds, warmup_points

__all__ = [
    "BOConfig",
    "CurriculumBO",
    "Journal",
    "JournalConfigError",
    "PosteriorGrid",
    "SearchResult",
    "TrialRecord",
    "is_feasible",
    "posterior_grid",
    "run_search",
    "select_best",
    "to_feasible",
    "validate_bounds",
    "warmup_points",
]
