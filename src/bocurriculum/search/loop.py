"""The search loop: warm-up, then Bayesian optimisation, with parallel trials and resume.

It knows nothing of what a trial does. ``objective(point, trial_id, attempt)`` runs on an
executor's worker and returns a dict with at least ``"objective"`` (a finite number, higher is
better); an optional ``"artefacts"`` mapping (file paths by name) goes to the journal's
artefacts column, an optional ``"files"`` mapping (relative path -> bytes) is written by the
driver under ``files_root`` (so a trial's results come back even from another machine of a
cluster), and every other key goes to the journal's metrics. The driver (this loop) is the
only writer of the journal.

Resume: rerunning with the same journal and configuration rebuilds the optimiser from the done
trials, redoes the trials that were running when the search stopped (the objective should pick
up its own checkpoints, e.g. in a directory named after ``trial_id``), and never runs a done
trial again.
"""

from __future__ import annotations

import logging
import math
import numbers
import os
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from bocurriculum.executors.base import Executor, validate_parallel
from bocurriculum.search.journal import Journal, TrialRecord
from bocurriculum.search.optimizer import CurriculumBO
from bocurriculum.search.space import is_feasible

logger = logging.getLogger(__name__)

Objective = Callable[[list[int], int, int], Mapping[str, Any]]
Reevaluate = Callable[[TrialRecord], float]

_REEVALUATION_KEY = "reevaluation"


@dataclass(frozen=True)
class SearchResult:
    """The end state of a search.

    Attributes:
        best: the chosen trial (highest objective, or highest re-evaluated score among the
            top ``top_k`` when a re-evaluation hook was given); None if no trial is done.
        trials: every trial in the journal, in id order.
        reevaluated: re-evaluation score by trial id (empty without a hook).
    """

    best: TrialRecord | None
    trials: tuple[TrialRecord, ...]
    reevaluated: dict[int, float] = field(default_factory=dict)

    @property
    def n_done(self) -> int:
        """Number of trials done."""
        return sum(t.status == "done" for t in self.trials)

    @property
    def n_failed(self) -> int:
        """Number of trials that failed after all retries."""
        return sum(t.status == "failed" for t in self.trials)

    def to_dict(self) -> dict[str, Any]:
        """The result as JSON-compatible builtins."""
        return {
            "best": None if self.best is None else self.best.to_dict(),
            "trials": [t.to_dict() for t in self.trials],
            "reevaluated": {str(k): v for k, v in self.reevaluated.items()},
        }


def select_best(
    trials: Sequence[TrialRecord],
    reevaluate: Reevaluate | None = None,
    top_k: int = 3,
    known: Mapping[int, float] | None = None,
) -> tuple[TrialRecord | None, dict[int, float]]:
    """Chooses the best done trial.

    Without ``reevaluate``: the highest objective (ties: the earlier trial). With it: the
    ``top_k`` trials by objective are scored by ``reevaluate(record)`` (e.g. on fresh
    validation episodes; never on test data) and the highest score wins.

    Args:
        trials: trials of any status; only done ones are considered.
        reevaluate: optional scoring hook, higher is better.
        top_k: how many of the best trials to re-evaluate (>= 1).
        known: scores already computed, by trial id; these trials are not re-evaluated.

    Returns:
        ``(best, scores)``: the chosen trial (None if none is done) and the re-evaluation
        scores by trial id.

    Raises:
        ValueError: if ``top_k < 1`` or the hook returns a non-finite score.
    """
    if isinstance(top_k, bool) or not isinstance(top_k, numbers.Integral) or top_k < 1:
        raise ValueError(f"top_k must be an integer >= 1; got {top_k!r}")
    done = sorted((t for t in trials if t.status == "done"),
                  key=lambda t: (-(t.objective or 0.0), t.id))
    if not done:
        return None, {}
    if reevaluate is None:
        return done[0], {}
    scores = dict(known or {})
    for trial in done[:top_k]:
        if trial.id not in scores:
            score = reevaluate(trial)
            if not _is_finite_number(score):
                raise ValueError(
                    f"reevaluate must return a finite number; got {score!r} for trial {trial.id}"
                )
            scores[trial.id] = float(score)
    top = done[:top_k]
    best = max(top, key=lambda t: (scores[t.id], -t.id))
    return best, {t.id: scores[t.id] for t in top}


def _is_finite_number(value: Any) -> bool:
    return (isinstance(value, numbers.Real) and not isinstance(value, bool)
            and math.isfinite(value))


def _split_result(result: Any) -> tuple[float, dict[str, Any], dict[str, Any]] | str:
    """``(objective, metrics, artefacts)`` from a trial's return value, or an error text."""
    if not isinstance(result, Mapping) or "objective" not in result:
        return (f"objective must return a dict with an 'objective' key; got "
                f"{type(result).__name__} {str(result)[:200]}")
    value = result["objective"]
    if not _is_finite_number(value):
        return f"the returned 'objective' must be a finite number; got {value!r}"
    artefacts = result.get("artefacts", {})
    if not isinstance(artefacts, Mapping):
        return f"the returned 'artefacts' must be a mapping of name to path; got {artefacts!r}"
    metrics = {k: v for k, v in result.items() if k not in ("objective", "artefacts")}
    return float(value), metrics, dict(artefacts)


def _write_files(root: str | Path | None, files: Mapping[str, bytes]) -> None:
    """Write a trial's returned files under ``root`` (atomically, skipping identical ones)."""
    if not files:
        return
    if root is None:
        logger.warning("a trial returned %d files but run_search has no files_root", len(files))
        return
    root = Path(root).resolve()
    for rel, data in files.items():
        path = (root / rel).resolve()
        if root not in path.parents or not isinstance(data, (bytes, bytearray)):
            raise ValueError(f"returned file {rel!r} must be bytes at a path inside {root}")
        if path.exists() and path.stat().st_size == len(data) and path.read_bytes() == data:
            continue  # the worker shares this filesystem: already in place
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".part")
        tmp.write_bytes(data)
        os.replace(tmp, path)


def _validate_warmup(warmup: Sequence[Sequence[int]], optimizer: CurriculumBO) -> list[list[int]]:
    box = optimizer.bounds
    points = []
    for i, p in enumerate(warmup):
        if not is_feasible(p, box):
            raise ValueError(
                f"warmup[{i}] must be a strictly increasing integer point inside the bounds "
                f"{box.tolist()}; got {list(p)!r}"
            )
        points.append([int(v) for v in p])
    if len({tuple(p) for p in points}) != len(points):
        raise ValueError(f"warmup points must be distinct; got {points}")
    return points


def run_search(
    objective: Objective,
    optimizer: CurriculumBO,
    journal: Journal,
    executor: Executor,
    warmup: Sequence[Sequence[int]],
    n_trials: int,
    parallel: int | None = None,
    max_retries: int = 2,
    progress: bool = True,
    config: Mapping[str, Any] | None = None,
    reevaluate: Reevaluate | None = None,
    top_k: int = 3,
    poll_s: float = 1.0,
    status: Callable[[list[int]], str] | None = None,
    files_root: str | Path | None = None,
) -> SearchResult:
    """Runs (or resumes) a search: the warm-up points, then ``n_trials`` BO trials.

    Up to ``parallel`` trials run at once: the warm-up points first, then BO points from
    ``optimizer.ask(k, pending=<points in flight>)`` as slots free up. A trial whose call
    raises, whose worker dies or whose result is invalid is retried up to ``max_retries``
    times, then marked failed (its point is never asked again) and the search goes on.

    Args:
        objective: picklable ``objective(point, trial_id, attempt) -> dict`` (see the module
            docstring); ``attempt`` counts from 1 and includes interrupted attempts.
        optimizer: a fresh optimiser (no observations); it is fed from the journal.
        journal: where trials are recorded; may hold an earlier run of the same search.
        executor: where the objective runs; the caller shuts it down.
        warmup: distinct valid points evaluated before any BO point (e.g.
            :func:`~bocurriculum.search.space.warmup_points`).
        n_trials: number of BO trials after the warm-up (the paper's N; >= 0).
        parallel: trials in flight at once (>= 1); default ``executor.parallel``.
        max_retries: retries of a failed trial (>= 0).
        progress: show a progress bar (done, running, failed, best so far, ETA).
        config: extra JSON-serialisable settings that identify the search (e.g. of the
            objective); stored with the optimiser settings and the warm-up points, and a
            resume with different values is refused.
        reevaluate: optional hook scoring the ``top_k`` trials before the best is chosen
            (see :func:`select_best`); it runs here in the driver, one trial after another,
            and each score is kept in the journal at once.
        top_k: trials to re-evaluate (>= 1).
        poll_s: seconds between progress refreshes while waiting (> 0).
        status: optional ``status(trial_ids_in_flight) -> str`` shown in the progress bar
            (e.g. how far each running trial's training is); it must be cheap.
        files_root: where the ``"files"`` a trial returns are written (see the module
            docstring); without it they are dropped.

    Returns:
        A :class:`SearchResult`.

    Raises:
        ValueError: on invalid arguments or an optimiser that already has observations.
        JournalConfigError: if the journal belongs to a search with another configuration.
    """
    parallel = validate_parallel(executor.parallel if parallel is None else parallel)
    for name, value, minimum in (("n_trials", n_trials, 0), ("max_retries", max_retries, 0)):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
            raise ValueError(f"{name} must be an integer >= {minimum}; got {value!r}")
    if not _is_finite_number(poll_s) or poll_s <= 0:
        raise ValueError(f"poll_s must be a finite number > 0 (seconds); got {poll_s!r}")
    if optimizer.n_observations:
        raise ValueError(
            f"optimizer must be fresh (it is rebuilt from the journal); it already has "
            f"{optimizer.n_observations} observations"
        )
    warm = _validate_warmup(warmup, optimizer)
    journal.ensure_config({"optimizer": optimizer.config.to_dict(), "warmup": warm,
                           "objective": dict(config or {})})

    interrupted = journal.requeue_running()
    if interrupted:
        logger.info("resuming: trials %s were interrupted and will be redone", interrupted)
    for point in warm[len(journal.trials(phase="warmup")):]:
        journal.add_trial("warmup", point)
    done = journal.completed()
    if done:
        optimizer.tell([list(t.point) for t in done], [t.objective for t in done])
    failed_points = [list(t.point) for t in journal.trials(status="failed")]
    queue = deque(t.id for t in journal.trials(status="pending"))  # warm-up first (id order)
    n_bo = len(journal.trials(phase="bo"))
    in_flight: dict[int, list[int]] = {}

    def start(trial_id: int) -> None:
        point = list(journal.get(trial_id).point)
        attempt = journal.mark_running(trial_id)
        executor.submit(trial_id, objective, point, trial_id, attempt)
        in_flight[trial_id] = point

    bar = tqdm(total=len(warm) + max(n_trials, n_bo), initial=len(done) + len(failed_points),
               desc="search", unit="trial", disable=not progress, dynamic_ncols=True)
    best = max((t.objective for t in done), default=None)

    def show() -> None:
        post = {"running": len(in_flight), "failed": len(failed_points),
                "best": "-" if best is None else f"{best:.4g}"}
        if status is not None and in_flight:
            post["now"] = status(sorted(in_flight))
        bar.set_postfix(post, refresh=True)

    try:
        show()
        while True:
            while queue and len(in_flight) < parallel:
                start(queue.popleft())
            free = min(parallel - len(in_flight), n_trials - n_bo)
            # BO points wait for a first observation, unless nothing else could produce one.
            if free > 0 and not queue and (optimizer.n_observations or not in_flight):
                try:
                    points = optimizer.ask(free, pending=list(in_flight.values()),
                                           exclude=failed_points)
                except RuntimeError as exc:  # every valid point is used: a tiny box
                    logger.warning("no new BO trials: %s", exc)
                    points, n_trials = [], n_bo
                for point in points:
                    trial_id = journal.add_trial("bo", point)
                    n_bo += 1
                    start(trial_id)
            if not in_flight:
                break
            show()
            for outcome in executor.wait(timeout=poll_s):
                trial_id = int(outcome.key)
                point = in_flight.pop(trial_id)
                parsed = _split_result(outcome.value) if outcome.ok else str(outcome.value)
                if not isinstance(parsed, str):
                    value, metrics, artefacts = parsed
                    try:
                        _write_files(files_root, metrics.pop("files", None) or {})
                    except (OSError, ValueError) as exc:  # a failed attempt, not a dead search
                        parsed = f"could not write the trial's returned files: {exc}"
                if not isinstance(parsed, str):
                    journal.mark_done(trial_id, value, metrics, artefacts)
                    optimizer.tell(point, value)
                    best = value if best is None else max(best, value)
                    bar.update(1)
                elif journal.record_failure(trial_id, parsed, max_retries):
                    logger.warning("trial %d %s failed, retrying: %s", trial_id, point,
                                   parsed.strip().splitlines()[-1] if parsed.strip() else "")
                    queue.appendleft(trial_id)
                else:
                    logger.warning("trial %d %s failed %d times, giving up: %s", trial_id,
                                   point, max_retries + 1, parsed)
                    failed_points.append(point)
                    bar.update(1)
            show()
    finally:
        bar.close()

    known = {int(k): float(v) for k, v in (journal.get_meta(_REEVALUATION_KEY) or {}).items()}

    def reevaluate_and_keep(trial: TrialRecord) -> float:
        score = reevaluate(trial)  # type: ignore[misc]  # only passed on when given
        if _is_finite_number(score):  # kept at once: a resumed search does not redo it
            known[trial.id] = float(score)
            journal.set_meta(_REEVALUATION_KEY, {str(k): v for k, v in known.items()})
        return score

    hook = reevaluate_and_keep if reevaluate is not None else None
    chosen, scores = select_best(journal.trials(), hook, top_k, known)
    return SearchResult(best=chosen, trials=tuple(journal.trials()), reevaluated=scores)
