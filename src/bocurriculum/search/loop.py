"""The search loop: warm-up, then Bayesian optimisation, with replicated trials, parallel runs
and resume, and a result that never depends on timing.

It knows nothing of what a trial does. A trial is a point trained with several seeds; each
seed is a *run*, the executors' unit of work, so the seeds of a trial run in parallel.
``objective(point, trial_id, seed, attempt)`` runs on an executor's worker and returns a dict
with at least ``"objective"`` (a finite number, higher is better); an optional
``"artefacts"`` mapping (file paths by name) goes to the run's artefacts, an optional
``"files"`` mapping (relative path -> bytes) is written by the driver under ``files_root`` (so
a run's results come back even from another machine of a cluster), and every other key goes to
the run's metrics. The driver (this loop) is the only writer of the journal. A trial's value is
the mean over its seeds, with its standard error.

Determinism. The point of BO trial ``n`` (ids count every trial, warm-up included) is asked of a
GP told exactly the done trials with id ``<= n - batch``, in id order, with the points of trials
``n - batch + 1 .. n - 1`` pending (fantasised); it is created only once all of those earlier
trials have finished. So the points, and everything after, depend on ``batch`` (part of the
search's configuration) and the results, never on ``parallel``, the executor, or which run
finished first. ``batch = 1`` is a fully sequential search; a larger batch lets more trials run
at once. Each trial's noise variance, given to the GP as fixed per-observation noise, is the
pooled within-trial variance of the told trials divided by its number of seeds (see
:func:`trial_noise`).

Resume: rerunning with the same journal and configuration redoes the runs that were running
when the search stopped (the objective should pick up its own checkpoints, e.g. in a directory
named after ``trial_id`` and ``seed``), and never runs a done run again.
"""

from __future__ import annotations

import logging
import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from bocurriculum.executors.base import Executor, validate_parallel
from bocurriculum.executors.files import write_files
from bocurriculum.search.journal import Journal, TrialRecord
from bocurriculum.search.model import pooled_variance
from bocurriculum.search.optimizer import CurriculumBO
from bocurriculum.search.space import is_feasible, is_integer

logger = logging.getLogger(__name__)

Objective = Callable[[list[int], int, int, int], Mapping[str, Any]]
RunKey = tuple[int, int]  # (trial id, seed)


@dataclass(frozen=True)
class SearchResult:
    """The end state of a search.

    Attributes:
        best: the recommended trial: the done warm-up or BO trial whose point has the
            highest posterior mean (None if no trial is done).
        ranked: ``(trial, posterior mean)`` of every done warm-up and BO trial, highest first.
        trials: every trial in the journal, in id order.
        diagnostics: :meth:`CurriculumBO.diagnostics` of the GP told every done warm-up
            and BO trial (the one that ranks them); ``None`` if none is done.
        length_scales: that GP's length scales.
    """

    best: TrialRecord | None
    ranked: tuple[tuple[TrialRecord, float], ...]
    trials: tuple[TrialRecord, ...]
    diagnostics: Mapping[str, Any] | None = None
    length_scales: tuple[float, ...] = ()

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
            "ranked": [[t.id, m] for t, m in self.ranked],
            "trials": [t.to_dict() for t in self.trials],
            "diagnostics": None if self.diagnostics is None else dict(self.diagnostics),
        }


def trial_noise(trials: Sequence[TrialRecord]) -> tuple[float | None, list[float | None]]:
    """The measured noise of done trials: the pooled within-trial variance of their seeds'
    values (``None`` when no trial has two seeds), and each trial's noise variance of its
    mean, ``pooled / n_seeds`` (``None`` entries when the pooled variance is unknown).

    Pooling over all trials is deliberate: a variance from 2-3 seeds of one trial alone is too
    noisy to use as that trial's own.
    """
    pooled = pooled_variance(t.values for t in trials)
    if pooled is None:
        return None, [None] * len(trials)
    return pooled, [pooled / max(len(t.values), 1) for t in trials]


def fit_optimizer(template: CurriculumBO, trials: Sequence[TrialRecord]) -> CurriculumBO:
    """A fresh optimiser of ``template``'s configuration told the done ``trials`` (in the
    order given).

    With ``seed_model`` (the default) it is told every done run's value with its seed label,
    so the GP has per-seed offsets and measures the noise net of them; without, each trial's
    mean with its measured noise (:func:`trial_noise`)."""
    opt = CurriculumBO.from_config(template.config)
    done = [t for t in trials if t.status == "done"]
    if not done:
        return opt
    if template.config.seed_model:
        runs = [(t, r) for t in done for r in t.runs if r.status == "done" and r.value is not None]
        opt.tell([list(t.point) for t, _ in runs], [float(r.value) for _, r in runs],  # type: ignore[arg-type]
                 seed=[int(r.seed) for _, r in runs])
    else:
        _, noise = trial_noise(done)
        opt.tell([list(t.point) for t in done], [float(t.objective) for t in done],  # type: ignore[arg-type]
                 noise_var=noise)
    return opt


def distinct_top(ranked: Sequence[tuple[TrialRecord, float]], k: int, spacing: float,
                 length_scales: Sequence[float]) -> list[tuple[TrialRecord, float]]:
    """The first ``k`` of ``ranked`` (highest posterior mean first) that are distinct: a
    point is skipped when it lies within ``spacing`` length scales of an already chosen one
    in every coordinate (so two picks differ by at least that much in some coordinate);
    ``spacing = 0`` keeps every distinct point. Fewer than ``k`` when the space holds fewer
    such points."""
    if not is_integer(k) or k < 0:
        raise ValueError(f"k must be an integer >= 0; got {k!r}")
    if not (isinstance(spacing, (int, float)) and math.isfinite(spacing) and spacing >= 0):
        raise ValueError(f"spacing must be a finite number >= 0 (in length scales); got "
                         f"{spacing!r}")
    ls = np.asarray(length_scales, dtype=float)
    chosen: list[tuple[TrialRecord, float]] = []
    for trial, mean in ranked:
        if len(chosen) == k:
            break
        p = np.asarray(trial.point, dtype=float)
        if any(tuple(c.point) == tuple(trial.point) or (
                spacing > 0 and np.all(np.abs(p - np.asarray(c.point)) < spacing * ls))
               for c, _ in chosen):
            continue
        chosen.append((trial, mean))
    return chosen


def rank_trials(template: CurriculumBO, trials: Sequence[TrialRecord]
                ) -> list[tuple[TrialRecord, float]]:
    """Done warm-up and BO trials by posterior mean (of a GP told all of them), highest
    first; ties keep id order."""
    return _rank(template, trials)[0]


def _rank(template: CurriculumBO, trials: Sequence[TrialRecord]
          ) -> tuple[list[tuple[TrialRecord, float]], CurriculumBO | None]:
    search = [t for t in trials if t.status == "done" and t.phase in ("warmup", "bo")]
    if not search:
        return [], None
    opt = fit_optimizer(template, search)
    by_point = {tuple(t.point): t for t in search}
    return [(by_point[tuple(p)], m) for p, m in opt.ranked()], opt


def log_diagnostics(journal: Journal, key: str, opt: CurriculumBO) -> dict[str, Any]:
    """Writes a fit's diagnostics to the journal (meta ``diagnostics:<key>``) and the log."""
    diag = opt.diagnostics()
    journal.set_meta(f"diagnostics:{key}", diag)
    p = "untested" if diag["p_value"] is None else f"{diag['p_value']:.3g}"
    logger.info(
        "GP fit %s: signal sd %.4g, seed sd %.4g, noise sd %.4g, p(no curriculum effect) %s"
        "%s%s", key, diag["signal_sd"], diag["seed_sd"], diag["noise_sd"], p,
        " (flat)" if diag["flat"] else "",
        f", at a bound: {', '.join(diag['at_bound'])}" if diag["at_bound"] else "")
    return diag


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


def _validate_seeds(name: str, seeds: Sequence[int]) -> list[int]:
    out = list(seeds)
    if (not out or len(set(out)) != len(out)
            or not all(isinstance(v, numbers.Integral) and not isinstance(v, bool) and v >= 0
                       for v in out)):
        raise ValueError(f"{name} must be distinct integers >= 0, at least one; got {out!r}")
    return [int(v) for v in out]


class _Driver:
    """Runs the pending runs of a journal on an executor, in (trial, seed) order, at most
    ``parallel`` at once; records every outcome and retries failed runs."""

    def __init__(self, objective: Objective, journal: Journal, executor: Executor, parallel: int,
                 max_retries: int, files_root: str | Path | None) -> None:
        self.objective = objective
        self.journal = journal
        self.executor = executor
        self.parallel = parallel
        self.max_retries = max_retries
        self.files_root = files_root
        self.in_flight: dict[RunKey, list[int]] = {}

    def start_pending(self) -> None:
        if len(self.in_flight) >= self.parallel:
            return
        trials = {t.id: t for t in self.journal.trials()}
        for run in self.journal.runs(status="pending"):
            if len(self.in_flight) >= self.parallel:
                return
            trial = trials[run.trial]
            key = (run.trial, run.seed)
            if trial.status == "failed" or key in self.in_flight:
                continue
            attempt = self.journal.mark_running(run.trial, run.seed)
            point = list(trial.point)
            self.executor.submit(key, self.objective, point, run.trial, run.seed, attempt)
            self.in_flight[key] = point

    def collect(self, timeout: float) -> int:
        """Records the outcomes that arrive within ``timeout`` s; returns how many runs ended
        for good (done or failed)."""
        ended = 0
        for outcome in self.executor.wait(timeout=timeout):
            trial_id, seed = outcome.key
            point = self.in_flight.pop((trial_id, seed))
            if self.journal.get(trial_id).status == "failed":
                continue  # a sibling seed failed for good: this run no longer matters
            parsed = _split_result(outcome.value) if outcome.ok else str(outcome.value)
            if not isinstance(parsed, str):
                value, metrics, artefacts = parsed
                try:
                    write_files(self.files_root, metrics.pop("files", None) or {})
                except (OSError, ValueError) as exc:  # a failed attempt, not a dead search
                    parsed = f"could not write the run's returned files: {exc}"
            if not isinstance(parsed, str):
                self.journal.mark_done(trial_id, seed, value, metrics, artefacts)
                ended += 1
            elif self.journal.record_failure(trial_id, seed, parsed, self.max_retries):
                logger.warning("trial %d %s seed %d failed, retrying: %s", trial_id, point, seed,
                               parsed.strip().splitlines()[-1] if parsed.strip() else "")
            else:
                logger.warning("trial %d %s seed %d failed %d times, giving up: %s", trial_id,
                               point, seed, self.max_retries + 1, parsed)
                ended += 1
        return ended


def _drive(driver: _Driver, plan: Callable[[], None], bar: Any, poll_s: float,
           show: Callable[[], None]) -> None:
    try:
        show()
        while True:
            plan()
            driver.start_pending()
            if not driver.in_flight:
                break
            show()
            bar.update(driver.collect(poll_s))
            show()
    finally:
        bar.close()


def _check_common(parallel: int, max_retries: int, poll_s: float) -> int:
    parallel = validate_parallel(parallel)
    if isinstance(max_retries, bool) or not isinstance(max_retries, numbers.Integral) \
            or max_retries < 0:
        raise ValueError(f"max_retries must be an integer >= 0; got {max_retries!r}")
    if not _is_finite_number(poll_s) or poll_s <= 0:
        raise ValueError(f"poll_s must be a finite number > 0 (seconds); got {poll_s!r}")
    return parallel


def run_search(
    objective: Objective,
    optimizer: CurriculumBO,
    journal: Journal,
    executor: Executor,
    warmup: Sequence[Sequence[int]],
    n_trials: int,
    seeds: Sequence[int] = (0,),
    first_seeds: Sequence[int] | None = None,
    batch: int = 1,
    parallel: int | None = None,
    max_retries: int = 2,
    progress: bool = True,
    config: Mapping[str, Any] | None = None,
    poll_s: float = 1.0,
    status: Callable[[list[RunKey]], str] | None = None,
    files_root: str | Path | None = None,
) -> SearchResult:
    """Runs (or resumes) a search: the warm-up points, then ``n_trials`` BO trials.

    Every trial trains its point with each of ``seeds`` (the first warm-up trial with
    ``first_seeds``, e.g. three seeds when ``seeds`` has one, so the noise is measured from the
    start). Up to ``parallel`` runs are in flight at once; BO trials are created by the rule in
    the module docstring. A run whose call raises, whose worker dies or whose result is invalid
    is retried up to ``max_retries`` times; after that its trial is failed (its point is never
    asked again) and, for a BO trial, replaced by a new one, so the search still ends with
    ``n_trials`` done BO trials when it can (at most ``n_trials`` replacements).

    Args:
        objective: picklable ``objective(point, trial_id, seed, attempt) -> dict`` (see the
            module docstring); ``attempt`` counts from 1 and includes interrupted attempts.
        optimizer: a fresh optimiser (no observations): the configuration of every GP fitted
            here.
        journal: where trials and runs are recorded; may hold an earlier run of this search.
        executor: where the objective runs; the caller shuts it down.
        warmup: distinct valid points evaluated before any BO point.
        n_trials: number of BO trials after the warm-up (the paper's N; >= 0).
        seeds: training seeds of every trial.
        first_seeds: training seeds of the first warm-up trial (default ``seeds``).
        batch: BO trials planned without each other's results (>= 1, <= len(warmup)).
        parallel: runs in flight at once (>= 1); default ``executor.parallel``. It changes
            where and when runs happen, never the result.
        max_retries: retries of a failed run (>= 0).
        progress: show a progress bar (runs done, running, failed, best so far).
        config: extra JSON-serialisable settings that identify the search (e.g. of the
            objective); stored with the optimiser settings, the seeds, the batch and the
            warm-up points, and a resume with different values is refused.
        poll_s: seconds between progress refreshes while waiting (> 0).
        status: optional ``status(runs_in_flight) -> str`` shown in the progress bar (e.g. how
            far each running run's training is); it must be cheap.
        files_root: where the ``"files"`` a run returns are written (see the module
            docstring); without it they are dropped.

    Returns:
        A :class:`SearchResult`.

    Raises:
        ValueError: on invalid arguments or an optimiser that already has observations.
        JournalConfigError: if the journal belongs to a search with another configuration.
    """
    parallel = _check_common(executor.parallel if parallel is None else parallel, max_retries,
                             poll_s)
    if isinstance(n_trials, bool) or not isinstance(n_trials, numbers.Integral) or n_trials < 0:
        raise ValueError(f"n_trials must be an integer >= 0; got {n_trials!r}")
    if optimizer.n_observations:
        raise ValueError(
            f"optimizer must be fresh (it is rebuilt from the journal); it already has "
            f"{optimizer.n_observations} observations"
        )
    warm = _validate_warmup(warmup, optimizer)
    if not warm:
        raise ValueError("warmup must hold at least one point")
    seeds = _validate_seeds("seeds", seeds)
    first = _validate_seeds("first_seeds", seeds if first_seeds is None else first_seeds)
    if isinstance(batch, bool) or not isinstance(batch, numbers.Integral) \
            or not 1 <= batch <= len(warm):
        raise ValueError(
            f"batch must be an integer in [1, {len(warm)}] (at most the number of warm-up "
            f"points); got {batch!r}"
        )
    journal.ensure_config({"optimizer": optimizer.config.to_dict(), "warmup": warm,
                           "seeds": seeds, "first_seeds": first, "batch": int(batch),
                           "objective": dict(config or {})})

    interrupted = journal.requeue_running()
    if interrupted:
        logger.info("resuming: runs %s were interrupted and will be redone", interrupted)
    for i, point in enumerate(warm[len(journal.trials(phase="warmup")):],
                              start=len(journal.trials(phase="warmup"))):
        journal.add_trial("warmup", point, first if i == 0 else seeds)

    exhausted = False

    def plan() -> None:
        nonlocal exhausted
        while not exhausted:
            if journal.trials(phase="confirm"):
                return  # the search ended before the confirmation began
            trials = [t for t in journal.trials() if t.phase in ("warmup", "bo")]
            bo = [t for t in trials if t.phase == "bo"]
            if (sum(t.status != "failed" for t in bo) >= n_trials
                    or len(bo) >= 2 * n_trials):
                return
            n = trials[-1].id + 1
            earlier = [t for t in trials if t.id <= n - batch]
            if any(t.status not in ("done", "failed") for t in earlier):
                return  # the GP of trial n is not complete yet
            window = [t for t in trials if t.id > n - batch]
            opt = fit_optimizer(optimizer, earlier)
            if opt.n_observations:
                log_diagnostics(journal, str(n), opt)
            try:
                point = opt.ask(1, pending=[list(t.point) for t in window],
                                exclude=[list(t.point) for t in trials
                                         if t.status == "failed" and t.id <= n - batch])[0]
            except RuntimeError as exc:  # every valid point is used: a tiny box
                logger.warning("no new BO trials: %s", exc)
                exhausted = True
                return
            journal.add_trial("bo", point, seeds)

    n_runs = len(first) + (len(warm) - 1 + n_trials) * len(seeds)
    ended = sum(r.status in ("done", "failed") for r in journal.runs())
    bar = tqdm(total=max(n_runs, ended), initial=ended, desc="search", unit="run",
               disable=not progress, dynamic_ncols=True)
    driver = _Driver(objective, journal, executor, parallel, max_retries, files_root)

    def show() -> None:
        done = journal.completed()
        best = max((t.objective for t in done), default=None)
        post = {"trials": f"{len(done)}/{len(warm) + n_trials}", "running": len(driver.in_flight),
                "failed": len(journal.trials(status="failed")),
                "best mean": "-" if best is None else f"{best:.4g}"}
        if status is not None and driver.in_flight:
            post["now"] = status(sorted(driver.in_flight))
        bar.set_postfix(post, refresh=True)

    _drive(driver, plan, bar, poll_s, show)
    trials = journal.trials()
    ranked, final = _rank(optimizer, trials)
    diag = None if final is None else log_diagnostics(journal, "final", final)
    return SearchResult(best=ranked[0][0] if ranked else None, ranked=tuple(ranked),
                        trials=tuple(trials), diagnostics=diag,
                        length_scales=() if final is None else
                        tuple(float(v) for v in final.length_scales))


def run_confirmation(
    objective: Objective,
    journal: Journal,
    executor: Executor,
    points: Sequence[Sequence[int]],
    seeds: Sequence[int],
    parallel: int | None = None,
    max_retries: int = 2,
    progress: bool = True,
    poll_s: float = 1.0,
    status: Callable[[list[RunKey]], str] | None = None,
    files_root: str | Path | None = None,
    phase: str = "confirm",
    by_seeds: bool = False,
) -> list[TrialRecord]:
    """Trains a fixed list of points with ``seeds`` as trials of ``phase`` (``"confirm"``:
    retraining candidates with fresh seeds; also ``"random"``, ``"random-confirm"`` and the
    races' later rounds). The trials are added once; a resume reuses them and checks they are
    the same (``points`` may extend the earlier list: the new ones are added). Returns them in
    the order of ``points``. ``by_seeds``: the phase holds one group of trials per set of
    seeds (a race's rounds), and only the group of ``seeds`` is this call's.

    Raises:
        ValueError: on invalid arguments, or if the journal holds trials of ``phase`` for other
            points or seeds.
    """
    parallel = _check_common(executor.parallel if parallel is None else parallel, max_retries,
                             poll_s)
    seeds = _validate_seeds("seeds", seeds)
    wanted = [[int(v) for v in p] for p in points]
    have = journal.trials(phase=phase)
    if by_seeds:
        have = [t for t in have if list(t.seeds) == seeds]
    if have and ([list(t.point) for t in have] != wanted[:len(have)]
            or any(list(t.seeds) != seeds for t in have)):
        what = {"confirm": "confirmation", "random": "random-search",
                "random-confirm": "random-search confirmation"}.get(phase, phase)
        raise ValueError(
            f"journal {journal.path} holds {what} trials of other points or seeds "
            f"({[list(t.point) for t in have]}); use a new output directory"
        )
    for p in wanted[len(have):]:  # new trials; a longer list extends the earlier one
        journal.add_trial(phase, p, seeds)
    journal.requeue_running()
    ids = [t.id for t in journal.trials(phase=phase) if not by_seeds or list(t.seeds) == seeds]
    ended = sum(r.status in ("done", "failed") for r in journal.runs() if r.trial in ids)
    bar = tqdm(total=len(ids) * len(seeds), initial=ended, desc=phase, unit="run",
               disable=not progress, dynamic_ncols=True)
    driver = _Driver(objective, journal, executor, parallel, max_retries, files_root)

    def show() -> None:
        post: dict[str, Any] = {"running": len(driver.in_flight)}
        if status is not None and driver.in_flight:
            post["now"] = status(sorted(driver.in_flight))
        bar.set_postfix(post, refresh=True)

    _drive(driver, lambda: None, bar, poll_s, show)
    return [journal.get(i) for i in ids]


def rank_by_observed(trials: Sequence[TrialRecord]) -> list[TrialRecord]:
    """Done trials by observed mean, highest first (ties: the earlier trial): random search's
    ranking, which has no model."""
    return sorted((t for t in trials if t.status == "done"), key=lambda t: (-t.objective, t.id))


def select_confirmed(confirmed: Sequence[TrialRecord]) -> TrialRecord | None:
    """The confirmation trial with the highest mean (ties: the earlier, i.e. the higher
    ranked by the GP); ``None`` when none is done."""
    done = [t for t in confirmed if t.status == "done"]
    if not done:
        return None
    return max(done, key=lambda t: (t.objective, -t.id))


def run_random_search(
    objective: Objective,
    journal: Journal,
    executor: Executor,
    draw: Callable[[int], Sequence[Sequence[int]]],
    n_trials: int,
    seeds: Sequence[int],
    **common: Any,
) -> list[TrialRecord]:
    """Random search's trials (phase ``"random"``): the first ``n_trials`` points of
    ``draw(n)`` (the first ``n`` of a fixed random sequence: a longer draw extends a shorter
    one), each trained with ``seeds``. A trial that fails for good is replaced by the next
    point of the sequence, as :func:`run_search` replaces a failed BO trial, so that random
    search ends with ``n_trials`` done trials when it can (at most ``n_trials``
    replacements). ``common``: the keyword arguments of :func:`run_confirmation`. Returns
    every random trial, failed ones included, in order."""
    extra = max(0, len(journal.trials(phase="random")) - n_trials)  # a resume's replacements
    while True:
        trials = run_confirmation(objective, journal, executor, draw(n_trials + extra), seeds,
                                  phase="random", **common)
        failed = sum(t.status == "failed" for t in trials)
        if failed <= extra or extra >= n_trials:
            return trials
        extra = min(failed, n_trials)
