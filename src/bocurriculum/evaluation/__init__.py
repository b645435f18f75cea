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
    "BUCKETS",
    "EVAL_SETS",
    "SETTING_SETS",
    "EpisodeResult",
    "EpisodeSpec",
    "episode_specs",
    "evaluate",
    "get_set",
    "read_csv",
    "run_batch",
    "summarize",
    "write_csv",
]
