"""Reading a study directory into one in-memory :class:`StudyResults` (the only I/O of ``report/``
besides writing the report itself).

Layout read (written by the pipeline)::

    STUDY/
      study.json                 {"config": {...}, "setting": "both", "timings": {step: seconds}}
      runs/{scheme}/seed_SS/     final-comparison training runs (bocurriculum.training.run)
      search/journal.sqlite      the trials and their runs (bocurriculum.search.journal)
      search/trials/trial_NNN/seed_SS/   training run dir of each run of a trial
      search/best.json           {"trial": id, "point": [...], "objective": y, "confirmed": ...}
      search/posterior.npz       optional, see :func:`posterior_arrays`
      eval/summary.json          {scheme: {seed: {label: summary}}}
      eval/{scheme}/seed_SS/{label}.csv   per-episode results, the same track seeds in the same
                                 order for every scheme and seed
      eval/bo_hard.gif           optional video of the BO agent

Every piece is optional: what is missing or unreadable is left empty and described in
:attr:`StudyResults.notes`, so that a report can be built from a study that is still running.
"""

from __future__ import annotations

import csv
import json
import math
import re
import sqlite3
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bocurriculum.config import DEFAULT_SCHEMES, SCHEME_NAMES
from bocurriculum.curriculum import Curriculum
from bocurriculum.errors import BocurriculumError, ConfigError
from bocurriculum.evaluation.metrics import EpisodeResult, read_csv, summarize

SCHEMES = DEFAULT_SCHEMES
"""The schemes every study has (a missing one is noted); others are read where present."""


def study_schemes(root: Path, listed: Sequence[str] | None = None) -> tuple[str, ...]:
    """The schemes of a study directory in the report's order: the ones it lists
    (``study.json``'s ``schemes``; without them the default ones), and every other known
    scheme with training runs or evaluation results there."""
    expected = set(listed) if listed else set(SCHEMES)
    found = {d.name for sub in ("runs", "eval") if (root / sub).is_dir()
             for d in (root / sub).iterdir() if d.is_dir()}
    return tuple(n for n in SCHEME_NAMES if n in expected or n in found)

_SEED_DIR = re.compile(r"^seed_(\d+)$")
_PAIR_KEY = re.compile(r"^mean_(\d+)_?(\d+)$")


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
        summary: ``summary.json`` (empty while the run is unfinished).
    """

    path: Path
    curriculum: Curriculum | None
    episodes: Mapping[str, np.ndarray]
    evaluations: Mapping[str, np.ndarray]
    summary: Mapping[str, Any]

    @property
    def finished(self) -> bool:
        """Whether the run wrote its ``summary.json``."""
        return bool(self.summary)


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
        posterior: arrays of ``search/posterior.npz`` (see :func:`posterior_arrays`), or None.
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
    best: Mapping[str, Any] | None
    posterior: Mapping[str, np.ndarray] | None
    eval_summary: Mapping[str, Mapping[str, Mapping[str, float]]]
    eval_episodes: Mapping[tuple[str, str], list[EpisodeResult]]
    eval_runs: Mapping[tuple[str, str], Mapping[int, list[EpisodeResult]]]
    video: Path | None
    notes: tuple[str, ...] = field(default_factory=tuple)
    random_best: Mapping[str, Any] | None = None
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


def _read_json(path: Path, notes: list[str]) -> Any:
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        notes.append(f"{path} could not be read ({err}); ignored")
        return None


def load_run(run_dir: str | Path, notes: list[str] | None = None) -> RunData:
    """Reads one training run directory (missing files give empty fields; so do damaged or
    cut-off ones, each with a note in ``notes`` when given).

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
    summary = _read_json(path / "summary.json", notes)
    if not isinstance(summary, dict):
        summary = {}
    return RunData(
        path=path,
        curriculum=curriculum,
        episodes=_read_columns(path / "episodes.csv", notes),
        evaluations=_read_columns(path / "evaluations.csv", notes),
        summary=summary,
    )


def _load_trials(search: Path, notes: list[str]) -> tuple[Any, ...]:
    path = search / "journal.sqlite"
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


def _best_from_trials(trials: Sequence[Any]) -> dict[str, Any] | None:
    done = [t for t in trials if t.status == "done" and t.objective is not None]
    if not done:
        return None
    best = max(done, key=lambda t: (t.objective, -t.id))
    return {"trial": best.id, "point": list(best.point), "objective": best.objective}


def _seed_dirs(path: Path) -> dict[int, Path]:
    out = {}
    if path.is_dir():
        for d in sorted(path.iterdir()):
            m = _SEED_DIR.match(d.name)
            if m and d.is_dir():
                out[int(m.group(1))] = d
    return out


def _load_posterior(path: Path, notes: list[str]) -> dict[str, np.ndarray] | None:
    if not path.exists():
        return None
    try:
        with np.load(path) as data:
            return {k: np.asarray(data[k]) for k in data.files}
    except (OSError, ValueError) as err:
        notes.append(f"{path} could not be read ({err}); posterior figure omitted")
        return None


def _load_eval(root: Path, notes: list[str], family):
    eval_dir = root / "eval"
    summary: dict[str, dict[str, dict[str, float]]] = {}
    episodes: dict[tuple[str, str], list[EpisodeResult]] = {}
    by_seed: dict[tuple[str, str], dict[int, list[EpisodeResult]]] = {}
    if not eval_dir.is_dir():
        notes.append("no evaluation results (eval/): the final evaluation has not run")
        return summary, episodes, by_seed
    for scheme in study_schemes(root):
        for seed, d in _seed_dirs(eval_dir / scheme).items():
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
    meta = _read_json(root / "study.json", notes)
    if meta is None:
        notes.append("no study.json: configuration and timings unknown")
        meta = {}
    config = meta.get("config") or {}
    family = _family(config, notes)
    setting = str(meta.get("setting") or config.get("setting") or family.default_setting)
    timings = {str(k): float(v) for k, v in (meta.get("timings") or {}).items()
               if isinstance(v, (int, float)) and not isinstance(v, bool)}
    busy = {str(k): (float(v[0]), float(v[1])) for k, v in (meta.get("busy") or {}).items()
            if isinstance(v, list) and len(v) == 2
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)}
    beside = {str(k): str(v) for k, v in (meta.get("beside") or {}).items()
              if isinstance(v, str) and k in timings}

    runs: dict[str, RunData] = {}
    seed_runs: dict[str, dict[int, RunData]] = {}
    listed = [n for n in meta.get("schemes") or () if n in SCHEME_NAMES] or None
    searched = listed is None or "bo" in listed  # a study without bo ran no search
    for scheme in study_schemes(root, listed):
        dirs = _seed_dirs(root / "runs" / scheme)
        if dirs:
            seed_runs[scheme] = {sd: load_run(d, notes) for sd, d in dirs.items()}
            runs[scheme] = seed_runs[scheme][min(dirs)]
        else:
            notes.append(f"no {scheme} training runs (runs/{scheme}/seed_*)")

    search = root / "search"
    search_notes = notes if searched else []  # nothing of a search is missing without one
    trials = _load_trials(search, search_notes)
    best = _read_json(search / "best.json", search_notes)
    if best is None:
        best = _best_from_trials(trials)
        if best is not None:
            search_notes.append("no search/best.json: the best done trial of the journal is "
                                "shown")

    random_best = (_read_json(search / "random_best.json", notes)
                   if (search / "random_best.json").exists() else None)
    posterior = _load_posterior(search / "posterior.npz", notes)
    eval_summary, eval_episodes, eval_runs = _load_eval(root, notes, family)
    video = root / "eval" / "bo_hard.gif"

    if not (meta or runs or trials or eval_summary):
        raise BocurriculumError(
            f"{root} holds no study (no study.json, no training runs, no search journal, no "
            "evaluation); pass the directory that `bocurriculum run --out DIR` wrote"
        )
    return StudyResults(
        root=root,
        reference=str(meta.get("reference") or ""),
        primary=tuple(str(v) for v in meta.get("primary") or ()),
        estimand=str(meta.get("estimand") or ""),
        rounds=tuple(int(v) for v in meta.get("rounds") or ()),
        spending=str(meta.get("spending") or "obrien-fleming"),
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

    (:func:`posterior_pairs` also reads the ``grid_ij_i``/``grid_ij_j`` names that
    ``bocurriculum.study.pipeline`` writes.)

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


@dataclass(frozen=True)
class PosteriorPair:
    """One 2-D slice of the GP posterior, ready to plot.

    Attributes:
        dims: the coordinates ``(i, j)``.
        grid_i, grid_j: axis values, shapes ``(n_i,)`` and ``(n_j,)``.
        mean, std: shape ``(n_i, n_j)``; ``[a, b]`` is at ``grid_i[a], grid_j[b]``.
    """

    dims: tuple[int, int]
    grid_i: np.ndarray
    grid_j: np.ndarray
    mean: np.ndarray
    std: np.ndarray


def _first(arrays: Mapping[str, np.ndarray], *keys: str) -> np.ndarray | None:
    for key in keys:
        if key in arrays:
            return arrays[key]
    return None


def posterior_pairs(arrays: Mapping[str, np.ndarray]) -> list[PosteriorPair]:
    """The pairs stored in ``posterior.npz`` arrays (see :func:`posterior_arrays`).

    Keys ``mean_ij``/``mean_i_j`` are accepted, and axes as ``grid_ij_i``/``grid_ij_j``
    (the pipeline's names), ``grid_ij_<i>`` or ``grid_<i>``. Pairs whose arrays are missing or
    inconsistent are skipped.
    """
    pairs = []
    for key in sorted(arrays):
        match = _PAIR_KEY.match(key)
        if not match:
            continue
        i, j = int(match.group(1)), int(match.group(2))
        tag = key[len("mean_"):]
        std = arrays.get(f"std_{tag}")
        gi = _first(arrays, f"grid_{tag}_i", f"grid_{tag}_{i}", f"grid_{i}")
        gj = _first(arrays, f"grid_{tag}_j", f"grid_{tag}_{j}", f"grid_{j}")
        mean = np.asarray(arrays[key], float)
        if std is None or gi is None or gj is None:
            continue
        gi, gj, std = np.ravel(gi).astype(float), np.ravel(gj).astype(float), np.asarray(std, float)
        if mean.shape != (len(gi), len(gj)) or std.shape != mean.shape:
            continue
        pairs.append(PosteriorPair((i, j), gi, gj, mean, std))
    return pairs
