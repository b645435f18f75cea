"""Evaluation: the paper's sets (:mod:`.sets`), a fast batched runner (:mod:`.runner`) and the
episode metrics with their aggregation (:mod:`.metrics`)."""

from bocurriculum.evaluation.metrics import EpisodeResult, read_csv, summarize, write_csv
from bocurriculum.evaluation.runner import evaluate, run_batch
from bocurriculum.evaluation.sets import (
    BUCKETS,
    EVAL_SETS,
    SETTING_SETS,
    EpisodeSpec,
    episode_specs,
    get_set,
)

__all__ = [
    "EpisodeResult",
    "summarize",
    "write_csv",
    "read_csv",
    "evaluate",
    "run_batch",
    "BUCKETS",
    "EVAL_SETS",
    "SETTING_SETS",
    "EpisodeSpec",
    "episode_specs",
    "get_set",
]
