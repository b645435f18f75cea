"""Reading a study directory into one in-memory :class:`StudyResults` (the only I/O of ``report/``
besides writing the report itself).

The directory's layout and its artefacts are :mod:`bocurriculum.artefacts`'s
(:class:`~bocurriculum.artefacts.StudyLayout`): ``study.json``, ``search/best.json``,
``search/random_best.json`` and ``search/posterior.npz`` are read through their classes
(older files through their migrations), the training runs' ``summary.json`` as
:class:`~bocurriculum.training.TrainResult`, the search journal with
:mod:`bocurriculum.search.journal`, and the per-episode test results
``eval/{scheme}/seed_SS/{label}.csv`` (the same track seeds in the same order for every
scheme and seed) one by one.

Every piece is optional: what is missing or unreadable is left empty and described in
:attr:`StudyResults.notes`, so that a report can be built from a study that is still running.
"""

from __future__ import annotations

import csv
import math
import sqlite3
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bocurriculum.artefacts import (
    Posterior,
    PosteriorPair,
    RandomPick,
    SearchPick,
    StudyLayout,
    StudyMeta,
)
from bocurriculum.config import DEFAULT_SCHEMES, SCHEME_NAMES, Score
from bocurriculum.curriculum import Curriculum
from bocurriculum.errors import BocurriculumError, ConfigError
from bocurriculum.evaluation.metrics import EpisodeResult, read_csv, summarize
from bocurriculum.training import TrainResult

SCHEMES = DEFAULT_SCHEMES
"""The schemes every study has (a missing one is noted); others are read where present."""


def study_schemes(root: Path, listed: Sequence[str] | None = None) -> tuple[str, ...]:
    """The schemes of a study directory in the report's order: the ones it lists
    (``study.json``'s ``schemes``; without them the default ones), and every other known
    scheme with training runs or evaluation results there."""
    expected = set(listed) if listed else set(SCHEMES)
    found = StudyLayout(root).schemes_found()
    return tuple(n for n in SCHEME_NAMES if n in expected or n in found)


@dataclass(frozen=True)
class RunData:
    """One training run as read from its run directory.

    Attributes:
        path: the run directory.
        curriculum: its curriculum, or None if ``curriculum.json`` is missing.
        episodes: columns of ``episodes.csv`` as float arrays (``episode``, ``timestep``,
            ``return``, ...), one entry per training episode.
        evaluations: columns of ``evaluations.csv`` (``episode``, ``return_mean``,
            ``return_std``, ...), one entry per validation.
        summary: ``summary.json``, None while the run is unfinished (or when it cannot be
            read).
    """

    path: Path
    curriculum: Curriculum | None
    episodes: Mapping[str, np.ndarray]
    evaluations: Mapping[str, np.ndarray]
    summary: TrainResult | None

    @property
    def finished(self) -> bool:
        """Whether the run wrote its ``summary.json``."""
        return self.summary is not None


@dataclass(frozen=True)
class StudyResults:
    """Everything the report needs from a study directory.

    Attributes:
        root: the study directory.
        config: ``StudyConfig.to_dict()`` as stored in ``study.json`` (empty if missing).
        setting: the curriculum setting of the study's env family (CarRacing: ``both``...).
        timings: wall-clock seconds per pipeline step.
        runs: one training run by scheme (``default``, ``manual``, ``bo``): its first seed.
        seed_runs: every final-comparison training run, ``{scheme: {seed: RunData}}``.
        trials: every BO trial in the journal, in id order (``TrialRecord`` objects).
        best: ``search/best.json`` or, without it, the best done trial; None if no trial is done.
        posterior: ``search/posterior.npz``, or None.
        eval_summary: ``{scheme: {label: summary}}`` over the episodes of all seeds pooled,
            summaries as :func:`bocurriculum.evaluation.metrics.summarize` returns.
        eval_episodes: per-episode results of one network per scheme (the first seed) by
            ``(scheme, label)``, for claims about those networks.
        eval_runs: per-episode results by ``(scheme, label)`` and training seed, for claims
            about curricula (over seeds).
        video: path of the BO agent's video, or None.
        notes: what was missing or could not be read.
        random_best: the random-search baseline's pick, or None.
        busy: ``{step: (busy, slots)}`` from ``study.json``: seconds the step's training
            runs were in flight, and the slot-seconds it had (``search.parallel`` x its wall
            time), over the sessions that recorded them (studies begun before this was
            recorded count only the later sessions); steps without them are absent.
    """

    root: Path
    config: Mapping[str, Any]
    setting: str
    timings: Mapping[str, float]
    runs: Mapping[str, RunData]
    seed_runs: Mapping[str, Mapping[int, RunData]]
    trials: tuple[Any, ...]
    best: SearchPick | None
    posterior: Posterior | None
    eval_summary: Mapping[str, Mapping[str, Mapping[str, float]]]
    eval_episodes: Mapping[tuple[str, str], list[EpisodeResult]]
    eval_runs: Mapping[tuple[str, str], Mapping[int, list[EpisodeResult]]]
    video: Path | None
    notes: tuple[str, ...] = field(default_factory=tuple)
    random_best: RandomPick | None = None
    """``search/random_best.json`` (the random-search baseline's pick), or None."""
    busy: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    beside: Mapping[str, str] = field(default_factory=dict)
    family: Any = None
    """The env family of the study (:class:`bocurriculum.families.EnvFamily`)."""
    reference: str = ""
    """The scheme the others are compared with (``study.json``'s ``reference``), or empty."""
    primary: tuple[str, ...] = ()
    """The study's primary comparison (``study.json``'s ``primary``), or empty."""
    estimand: str = ""
    """The paired verdicts' estimand (``study.json``'s ``estimand``), or empty."""
    rounds: tuple[int, ...] = ()
    """The final comparison's rounds (``study.json``'s ``rounds``), or empty: one round."""
    spending: str = "obrien-fleming"
    """The rounds' alpha spending (``study.json``'s ``spending``)."""
    searched: bool = True
    """Whether the study searched (``bo`` among its schemes); without a search no search
    journal, posterior or BO video is missing."""
    """``{step: step it ran beside}`` from ``study.json`` (e.g. the baselines trained on the
    slots the search left free)."""

    def section(self, name: str) -> Mapping[str, Any]:
        """One section of the stored configuration (``train``, ``search``, ...), or ``{}``."""
        value = self.config.get(name, {})
        return value if isinstance(value, Mapping) else {}

    @property
    def score(self) -> Score:
        """What scored the study's runs (``study.score``; the return for studies written
        before it)."""
        return Score.from_config(self.config)

    @property
    def score_words(self) -> str:
        """The score as the report names it: ``return`` or ``mean success_rate``."""
        return "return" if self.score.is_return else self.score.name

    def episode_scorer(self) -> Callable[[EpisodeResult], float]:
        """``result -> float``: one test episode's value of the study's score (its return,
        or its metric), the metric looked up once."""
        score = self.score
        if score.is_return or self.family is None:
            return lambda result: result.episode_return
        metric = self.family.score_metric(score.name)
        return lambda result: float(getattr(result, metric))


def _read_columns(path: Path, notes: list[str] | None = None) -> dict[str, np.ndarray]:
    """Columns of a CSV file as float arrays; ``True``/``False`` become 1/0, blanks NaN (a row
    cut off by a kill gives NaN in its missing fields). An unreadable file gives ``{}`` and a
    note."""
    if not path.exists():
        return {}
    try:
        with path.open(newline="") as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        if notes is not None:
            notes.append(f"{path} could not be read ({err}); ignored")
        return {}
    if not rows:
        return {}

    def num(v: str | None) -> float:
        if v is None or v == "":
            return math.nan
        if v in ("True", "False"):
            return float(v == "True")
        try:
            return float(v)
        except ValueError:
            return math.nan

    return {k: np.array([num(r.get(k)) for r in rows]) for k in rows[0]}


def _read(path: Path, read, notes: list[str], omitted: str = "ignored") -> Any:
    """``read()`` (an artefact through its class, None when missing); a damaged file gives
    None and a note."""
    try:
        return read()
    except (OSError, ValueError, RuntimeError, BocurriculumError) as err:
        notes.append(f"{path} could not be read ({err}); {omitted}")
        return None


def load_run(run_dir: str | Path, notes: list[str] | None = None,
             summary_format: int = 0) -> RunData:
    """Reads one training run directory (missing files give empty fields; so do damaged or
    cut-off ones, each with a note in ``notes`` when given). ``summary_format``: the format
    of its ``summary.json`` (a study's ``formats``; 0 reads every one).

    Raises:
        FileNotFoundError: if ``run_dir`` is not a directory.
    """
    path = Path(run_dir)
    if not path.is_dir():
        raise FileNotFoundError(f"training run directory {path} does not exist")
    notes = [] if notes is None else notes
    curriculum = None
    if (path / "curriculum.json").exists():
        try:
            curriculum = Curriculum.load(path / "curriculum.json")
        except (OSError, ValueError, KeyError, TypeError) as err:
            notes.append(f"{path / 'curriculum.json'} could not be read ({err}); ignored")
    summary = (_read(path / "summary.json", lambda: TrainResult.load(path, summary_format),
                     notes) if (path / "summary.json").exists() else None)
    return RunData(
        path=path,
        curriculum=curriculum,
        episodes=_read_columns(path / "episodes.csv", notes),
        evaluations=_read_columns(path / "evaluations.csv", notes),
        summary=summary,
    )


def _load_trials(path: Path, notes: list[str]) -> tuple[Any, ...]:
    if not path.exists():
        notes.append("no BO search journal (search/journal.sqlite): the BO search has not run")
        return ()
    try:
        from bocurriculum.search.journal import Journal

        with Journal(path) as journal:
            return tuple(journal.trials())
    except (sqlite3.Error, ImportError, OSError, ValueError, BocurriculumError) as err:
        notes.append(f"the BO journal {path} could not be read ({err}); trials omitted")
        return ()


def _best_from_trials(trials: Sequence[Any]) -> SearchPick | None:
    done = [t for t in trials if t.status == "done" and t.objective is not None]
    if not done:
        return None
    best = max(done, key=lambda t: (t.objective, -t.id))
    return SearchPick(trial=best.id, point=tuple(best.point), objective=best.objective)


def _load_eval(root: Path, notes: list[str], family):
    layout = StudyLayout(root)
    eval_dir = layout.eval
    summary: dict[str, dict[str, dict[str, float]]] = {}
    episodes: dict[tuple[str, str], list[EpisodeResult]] = {}
    by_seed: dict[tuple[str, str], dict[int, list[EpisodeResult]]] = {}
    if not eval_dir.is_dir():
        notes.append("no evaluation results (eval/): the final evaluation has not run")
        return summary, episodes, by_seed
    for scheme in study_schemes(root):
        for seed, d in layout.eval_seeds(scheme).items():
            for path in sorted(d.glob("*.csv")):
                try:
                    results = read_csv(path, family)
                except (KeyError, ValueError, TypeError, OSError, csv.Error) as err:
                    notes.append(f"{path} could not be read ({err}); ignored")
                    continue
                if results:
                    by_seed.setdefault((scheme, path.stem), {})[seed] = results
    for (scheme, label), seeds in by_seed.items():
        first = min(seeds)
        episodes[(scheme, label)] = seeds[first]
        pooled = [r for sd in sorted(seeds) for r in seeds[sd]]
        summary.setdefault(scheme, {})[label] = summarize(pooled, family)
    return summary, episodes, by_seed


def _family(config: Mapping[str, Any], notes: list[str]):
    from bocurriculum.errors import ConfigError
    from bocurriculum.families import get_family

    env = config.get("env") if isinstance(config.get("env"), dict) else {}
    spec = env.get("family")
    try:
        return get_family(spec)
    except ConfigError as err:
        notes.append(f"the study's env family could not be loaded ({err}); CarRacing's "
                     "labels are used")
        return get_family()


def load_study(study_dir: str | Path) -> StudyResults:
    """Reads a study directory; every missing piece is left empty and noted.

    Args:
        study_dir: the directory a ``bocurriculum run`` wrote.

    Returns:
        A :class:`StudyResults`.

    Raises:
        FileNotFoundError: if ``study_dir`` is not a directory.
        BocurriculumError: if it holds none of the pieces of a study.
    """
    root = Path(study_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"study directory {root} does not exist")
    notes: list[str] = []
    layout = StudyLayout(root)
    meta: StudyMeta | None = _read(layout.study_json, layout.read_meta, notes)
    if meta is None and not layout.study_json.exists():
        notes.append("no study.json: configuration and timings unknown")
    config = meta.config if meta is not None else {}
    family = _family(config, notes)
    setting = str((meta.setting if meta is not None else "") or config.get("setting")
                  or family.default_setting)
    timings = dict(meta.timings) if meta is not None else {}
    busy = dict(meta.busy) if meta is not None else {}
    beside = ({k: v for k, v in meta.beside.items() if k in timings} if meta is not None
              else {})
    summary_format = meta.format_of("run_summary") if meta is not None else 0

    runs: dict[str, RunData] = {}
    seed_runs: dict[str, dict[int, RunData]] = {}
    listed = [n for n in (meta.schemes if meta is not None else ()) if n in SCHEME_NAMES] or None
    searched = listed is None or "bo" in listed  # a study without bo ran no search
    for scheme in study_schemes(root, listed):
        dirs = layout.run_seeds(scheme)
        if dirs:
            seed_runs[scheme] = {sd: load_run(d, notes, summary_format)
                                 for sd, d in dirs.items()}
            runs[scheme] = seed_runs[scheme][min(dirs)]
        else:
            notes.append(f"no {scheme} training runs (runs/{scheme}/seed_*)")

    search_notes = notes if searched else []  # nothing of a search is missing without one
    trials = _load_trials(layout.journal, search_notes)
    best = _read(layout.best, layout.read_best, search_notes)
    if best is None:
        best = _best_from_trials(trials)
        if best is not None:
            search_notes.append("no search/best.json: the best done trial of the journal is "
                                "shown")

    random_best = _read(layout.random_best, layout.read_random_best, notes)
    posterior = _read(layout.posterior, layout.read_posterior, notes, "posterior figure omitted")
    eval_summary, eval_episodes, eval_runs = _load_eval(root, notes, family)
    video = layout.video

    if not (meta or runs or trials or eval_summary):
        raise BocurriculumError(
            f"{root} holds no study (no study.json, no training runs, no search journal, no "
            "evaluation); pass the directory that `bocurriculum run --out DIR` wrote"
        )
    return StudyResults(
        root=root,
        reference=meta.reference if meta is not None else "",
        primary=meta.primary if meta is not None else (),
        estimand=meta.estimand if meta is not None else "",
        rounds=meta.rounds if meta is not None else (),
        spending=meta.spending if meta is not None else StudyMeta.spending,
        searched=searched,
        config=config,
        setting=setting,
        timings=timings,
        busy=busy,
        beside=beside,
        family=family,
        runs=runs,
        seed_runs=seed_runs,
        trials=trials,
        best=best,
        posterior=posterior,
        eval_summary=eval_summary,
        eval_episodes=eval_episodes,
        eval_runs=eval_runs,
        video=video if video.exists() else None,
        notes=tuple(notes),
        random_best=random_best,
    )


# ---------------------------------------------------------------------------- posterior
def posterior_arrays(grids: Sequence[Any], X: Any | None = None, y: Any | None = None
                     ) -> dict[str, np.ndarray]:
    """The arrays of ``search/posterior.npz`` from 2-D posterior slices.

    One way to write the file::

        grids = [posterior_grid(bo, (i, j)) for i, j in pairs]
        np.savez(path, **posterior_arrays(grids, bo.X, bo.y))

    (:func:`posterior_pairs` also reads the ``grid_ij_i``/``grid_ij_j`` names that the study
    writes, :meth:`bocurriculum.artefacts.Posterior.to_arrays`.)

    Args:
        grids: :class:`bocurriculum.search.posterior.PosteriorGrid` objects (or anything with
            ``dims``, ``axis_i``, ``axis_j``, ``mean``, ``std``), one per pair of changepoints.
        X: evaluated points, shape ``(m, d)`` (default: none).
        y: their objectives, shape ``(m,)``.

    Returns:
        ``{"mean_ij", "std_ij"}`` (``n_i x n_j``; ``[a, b]`` is at ``grid_i[a], grid_j[b]``) for
        each pair, ``grid_i`` for each coordinate, ``fixed_ij`` (the full point the other
        coordinates are held at) where known, and ``X``, ``y``.

    Raises:
        ConfigError: if shapes disagree.
    """
    out: dict[str, np.ndarray] = {}
    for g in grids:
        i, j = (int(v) for v in g.dims)
        mean, std = np.asarray(g.mean, float), np.asarray(g.std, float)
        ai, aj = np.asarray(g.axis_i, float), np.asarray(g.axis_j, float)
        if mean.shape != (len(ai), len(aj)) or std.shape != mean.shape:
            raise ConfigError(
                f"posterior pair ({i}, {j}): mean and std must have shape "
                f"(len(axis_i), len(axis_j)) = {(len(ai), len(aj))}; got {mean.shape}, {std.shape}"
            )
        out[f"mean_{i}{j}"], out[f"std_{i}{j}"] = mean, std
        out[f"grid_{i}"], out[f"grid_{j}"] = ai, aj
        if getattr(g, "fixed", None) is not None:
            out[f"fixed_{i}{j}"] = np.asarray(g.fixed, float)
    if X is not None:
        out["X"] = np.asarray(X, float).reshape(len(np.asarray(X)), -1)
        out["y"] = np.asarray(y if y is not None else np.full(len(out["X"]), np.nan), float)
    return out


def posterior_pairs(arrays: Mapping[str, np.ndarray]) -> list[PosteriorPair]:
    """The pairs stored in ``posterior.npz`` arrays (see :func:`posterior_arrays`), read as a
    file of any version (:meth:`bocurriculum.artefacts.Posterior.from_arrays`, format 0).

    Keys ``mean_ij``/``mean_i_j`` are accepted, and axes as ``grid_ij_i``/``grid_ij_j``
    (the pipeline's names), ``grid_ij_<i>`` or ``grid_<i>``. Pairs whose arrays are missing or
    inconsistent are skipped.
    """
    return list(Posterior.from_arrays(arrays, 0).pairs)
