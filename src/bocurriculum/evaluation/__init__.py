"""Evaluation: evaluation sets and fixed episode lists (:mod:`.sets`), a fast batched runner
(:mod:`.runner`) and the episode results with their aggregation (:mod:`.metrics`). The sets
themselves belong to each env family (``bocurriculum.families``)."""

from bocurriculum.evaluation.metrics import EpisodeResult, read_csv, summarize, write_csv
from bocurriculum.evaluation.runner import evaluate, run_batch
from bocurriculum.evaluation.sets import EpisodeSpec, EvalSet, SettingSets, episode_specs, grid

__all__ = [
    "EpisodeResult",
    "EpisodeSpec",
    "EvalSet",
    "SettingSets",
    "episode_specs",
    "evaluate",
    "grid",
    "read_csv",
    "run_batch",
    "summarize",
    "write_csv",
]
