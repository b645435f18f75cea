"""The study directory: :class:`StudyLayout` owns where each of its files lives, and one frozen
dataclass per artefact says what the file holds, written with a format version and read
through explicit migrations from the older files this package wrote.

Layout (:class:`StudyLayout`'s paths)::

    STUDY/study.json                        StudyMeta: the configuration, timings, formats
    STUDY/runs/{scheme}/seed_SS/            final-comparison training runs; summary.json is
                                            bocurriculum.training.TrainResult
    STUDY/search/journal.sqlite             the trials and their runs (its own schema:
                                            bocurriculum.search.journal)
    STUDY/search/trials/trial_NNN/seed_SS/  each run of a trial
    STUDY/search/best.json                  SearchPick: the BO search's confirmed pick
    STUDY/search/random_best.json           RandomPick: the random-search baseline's pick
    STUDY/search/posterior.npz              Posterior: 2-D slices of the GP posterior
    STUDY/eval/summary.json                 EvalSummary: {scheme: {seed: {label: summary}}}
    STUDY/eval/fingerprints.json            {scheme: {seed: the tester's numerics fingerprint}}
    STUDY/eval/{scheme}/seed_SS/{label}.csv per-episode test results
    STUDY/eval/bo_hard.gif                  the BO agent's video
    STUDY/prefixes/                         shared training prefixes (training.prefixes)
    STUDY/report.md, report.html, figures/

Formats. Each artefact class has ``FORMAT``, the version this package writes, and ``KIND``,
its name in ``study.json``. ``study.json`` carries its own ``"format"`` and, in ``"formats"``,
the version of every other artefact: :meth:`StudyLayout.record_formats` (when a study is
opened) records the current version of each artefact the study has not written yet, so the
bytes of ``best.json`` and ``eval/summary.json`` stay as they were. A file whose version is
not recorded is version 0, "written before formats": its class's migration from 0 reads every
shape the earlier versions of this package wrote (a key added later gets the value that held
before it existed), and a current file unchanged, so an artefact that an earlier version
began and this one continues (``eval/summary.json``, written agent by agent) reads right
either way. ``from_json(data, format)`` applies the migrations from ``format`` up, then reads
the current shape strictly.

Nothing here imports NumPy at module level (the posterior's methods import it), so the
CLI's checks load no numerics library by reading a study.
"""

from __future__ import annotations

import dataclasses
import re
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from bocurriculum.errors import ConfigError
from bocurriculum.utils import read_json, write_json_atomic

if TYPE_CHECKING:
    import numpy as np

_SEED_DIR = re.compile(r"^seed_(\d+)$")


def migrate(kind: str, data: Any, format: int, current: int,
            steps: Mapping[int, Callable[[Any], Any]]) -> Any:
    """``data`` of version ``format`` brought to ``current`` by ``steps[v]`` (``v`` to
    ``v + 1``), one after the other.

    Raises:
        ValueError: for a version this package does not know (a newer package wrote it).
    """
    if isinstance(format, bool) or not isinstance(format, int) or not 0 <= format <= current:
        raise ValueError(f"{kind} format {format!r} is not one this version reads (0 to "
                         f"{current}); a newer bocurriculum wrote it: upgrade to read it")
    for version in range(format, current):
        data = steps[version](data)
    return data


def _dict(value: Any, what: str) -> dict:
    if not isinstance(value, Mapping):
        raise TypeError(f"{what} must be an object; got {type(value).__name__}")
    return dict(value)


def _list(value: Any, what: str) -> list:
    if not isinstance(value, (list, tuple)):
        raise TypeError(f"{what} must be a list; got {type(value).__name__}")
    return list(value)


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


# ---------------------------------------------------------------------------- study.json
def _study_from_v0(data: dict) -> dict:
    """``study.json`` before formats: ``config``, ``setting`` and ``timings`` from the first
    version; later ones added ``busy``, ``beside``, ``fingerprint``, ``reference``,
    ``schemes``, ``parallel``, then ``primary``, ``estimand``, ``rounds`` and ``spending``."""
    data = _dict(data, "study.json")
    if "config" not in data:
        raise KeyError("config")
    return {
        "config": data["config"],
        "setting": data.get("setting") or "",
        "timings": data.get("timings") or {},
        # studies from before study.reference compared every scheme with BO
        "reference": data.get("reference", "bo"),
        "primary": data.get("primary") or [],
        "estimand": data.get("estimand") or "",
        "rounds": data.get("rounds") or [],  # one round
        "spending": data.get("spending") or StudyMeta.spending,
        "schemes": data.get("schemes") or [],  # not recorded: the directory's are read
        "parallel": data.get("parallel"),
        "fingerprint": data.get("fingerprint"),  # before fingerprints: none
        "busy": data.get("busy") or {},  # before busy time: only later sessions count
        "beside": data.get("beside") or {},
        "formats": data.get("formats") or {},
    }


@dataclass(frozen=True)
class StudyMeta:
    """``study.json``: what the study records beside its results (its configuration's
    identity, the report's comparison, the numerics fingerprint, each step's time, and the
    formats of its other artefacts)."""

    KIND: ClassVar[str] = "study"
    FORMAT: ClassVar[int] = 1
    WHAT: ClassVar[str] = "the study's configuration and timings"
    FIX: ClassVar[str] = "restore it, or use a new --out directory"

    config: Mapping[str, Any]
    """``StudyConfig.identity()``: a different one is refused on resume."""
    setting: str
    timings: Mapping[str, float] = field(default_factory=dict)
    """Wall-clock seconds per step."""
    reference: str = ""
    """The scheme the report compares the others with."""
    primary: tuple[str, ...] = ()
    """The primary comparison ``(a, b)``, or empty."""
    estimand: str = ""
    rounds: tuple[int, ...] = ()
    """The final comparison's rounds (seeds after each), or empty: one round."""
    spending: str = "obrien-fleming"
    schemes: tuple[str, ...] = ()
    """The schemes the study was last opened with (empty: not recorded)."""
    parallel: int | None = None
    fingerprint: Mapping[str, Any] | None = None
    """The numerics fingerprint the study was started under (None until known)."""
    busy: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    """``{step: (busy seconds, slot-seconds)}`` (see ``StudyRecord._timing``)."""
    beside: Mapping[str, str] = field(default_factory=dict)
    """``{step: the step it ran beside}``."""
    formats: Mapping[str, int] = field(default_factory=dict)
    """``{kind: format}`` of the study's other artefacts; a kind absent is version 0."""

    def to_json(self) -> dict:
        return {"format": self.FORMAT, "config": dict(self.config), "setting": self.setting,
                "timings": dict(self.timings), "reference": self.reference,
                "primary": list(self.primary), "estimand": self.estimand,
                "rounds": list(self.rounds), "spending": self.spending,
                "schemes": list(self.schemes), "parallel": self.parallel,
                "fingerprint": None if self.fingerprint is None else dict(self.fingerprint),
                "busy": {k: list(v) for k, v in self.busy.items()},
                "beside": dict(self.beside), "formats": dict(self.formats)}

    @classmethod
    def from_json(cls, data: Any, format: int | None = None) -> StudyMeta:
        """``format``: the file's version (default: its ``"format"``, 0 without one)."""
        if format is None:
            format = data.get("format", 0) if isinstance(data, Mapping) else 0
        d = migrate("study.json", data, format, cls.FORMAT, {0: _study_from_v0})
        timings = {str(k): float(v) for k, v in _dict(d["timings"], "timings").items()
                   if _number(v)}
        busy = {str(k): (float(v[0]), float(v[1]))
                for k, v in _dict(d["busy"], "busy").items()
                if isinstance(v, (list, tuple)) and len(v) == 2 and all(map(_number, v))}
        fp = d["fingerprint"]
        return cls(
            config=_dict(d["config"], "config"), setting=str(d["setting"]), timings=timings,
            reference=str(d["reference"] or ""),
            primary=tuple(str(v) for v in _list(d["primary"], "primary")),
            estimand=str(d["estimand"] or ""),
            rounds=tuple(int(v) for v in _list(d["rounds"], "rounds")),
            spending=str(d["spending"]),
            schemes=tuple(str(v) for v in _list(d["schemes"], "schemes")),
            parallel=None if d["parallel"] is None else int(d["parallel"]),
            fingerprint=None if fp is None else _dict(fp, "fingerprint"),
            busy=busy,
            beside={str(k): str(v) for k, v in _dict(d["beside"], "beside").items()
                    if isinstance(v, str)},
            formats={str(k): int(v) for k, v in _dict(d["formats"], "formats").items()})

    def with_formats(self, formats: Mapping[str, int]) -> StudyMeta:
        return dataclasses.replace(self, formats={**self.formats, **formats})

    def format_of(self, kind: str) -> int:
        """The recorded format of the artefact ``kind``; 0 (written before formats) when none
        is recorded."""
        return int(self.formats.get(kind, 0))


# ---------------------------------------------------------------------------- the picks
def _pick_from_v0(data: dict, keys: Sequence[str]) -> dict:
    """A pick before formats. The first ``best.json`` held ``trial``, ``point``,
    ``objective`` and ``run_dir`` (dropped: the report never read it); then came
    ``stderr``, ``phase``, ``recommended``, ``ranked``, ``confirmed`` and ``rule``, then
    ``diagnostics`` (before them the report says the search predates the GP's diagnostics),
    ``space`` and ``schedule``, ``warmup`` and ``race``: each absent one is "not recorded"."""
    data = _dict(data, "the pick")
    for key in ("trial", "point", "objective"):
        if key not in data:
            raise KeyError(key)
    empty: dict[str, Any] = {"stderr": None, "phase": None, "recommended": None, "ranked": [],
                             "confirmed": [], "diagnostics": None, "race": None, "warmup": [],
                             "space": None, "schedule": [], "rule": ""}
    return {k: data[k] if k in data else empty[k] for k in keys}


@dataclass(frozen=True)
class Pick:
    """What a search picked (the fields its two files share); the entries of ``ranked`` and
    ``confirmed`` are the records the search step writes (``trial``, ``point``, ``mean``,
    ``stderr``, ...)."""

    KIND: ClassVar[str] = ""
    FORMAT: ClassVar[int] = 1
    WHAT: ClassVar[str] = ""
    FIX: ClassVar[str] = ""
    #: The file's keys, in the order they are written.
    KEYS: ClassVar[tuple[str, ...]] = ()

    trial: int
    point: tuple[int, ...]
    objective: float | None
    stderr: float | None = None
    phase: str | None = None
    """The phase of the pick's trial (``confirm``, ``race``, ``warmup``, ...)."""
    ranked: tuple[Mapping[str, Any], ...] = ()
    confirmed: tuple[Mapping[str, Any], ...] = ()
    race: Mapping[str, Any] | None = None
    """The race's record (bocurriculum.study.race), or None without a race."""
    rule: str = ""
    """How the pick was chosen, in words."""

    def to_json(self) -> dict:
        out = {}
        for key in self.KEYS:
            value = getattr(self, key)
            if key in ("point",):
                value = list(value)
            elif key in ("ranked", "confirmed"):
                value = [dict(v) for v in value]
            elif key in ("warmup", "schedule"):
                value = [list(v) for v in value]
            elif isinstance(value, Mapping):
                value = dict(value)
            out[key] = value
        return out

    @classmethod
    def from_json(cls, data: Any, format: int = 0) -> Pick:
        d = migrate(cls.KIND, data, format, cls.FORMAT,
                    {0: lambda v: _pick_from_v0(v, cls.KEYS)})
        d = _dict(d, cls.KIND)
        missing = [k for k in cls.KEYS if k not in d]
        if missing:
            raise KeyError(", ".join(missing))
        values: dict[str, Any] = {}
        for key in cls.KEYS:
            v = d[key]
            if key == "trial":
                v = int(v)
            elif key == "point":
                v = tuple(_list(v, key))
            elif key in ("ranked", "confirmed"):
                v = tuple(_dict(r, key) for r in _list(v, key))
            elif key in ("warmup", "schedule"):
                v = tuple(tuple(_list(r, key)) for r in _list(v, key))
            elif key in ("recommended", "diagnostics", "race") and v is not None:
                v = _dict(v, key)
            elif key == "rule":
                v = str(v or "")
            values[key] = v
        return cls(**values)


@dataclass(frozen=True)
class SearchPick(Pick):
    """``search/best.json``: the BO search's pick, its confirmation and the GP's
    diagnostics."""

    KIND: ClassVar[str] = "best"
    WHAT: ClassVar[str] = "the curriculum the search picked"
    FIX: ClassVar[str] = ("move it away and rerun: the pick is recomputed from "
                          "search/journal.sqlite, whose finished trials are reused")
    KEYS: ClassVar[tuple[str, ...]] = (
        "trial", "point", "objective", "stderr", "phase", "recommended", "ranked",
        "confirmed", "diagnostics", "race", "warmup", "space", "schedule", "rule")

    recommended: Mapping[str, Any] | None = None
    """The first of ``ranked`` (the GP's top point)."""
    diagnostics: Mapping[str, Any] | None = None
    """:meth:`bocurriculum.search.CurriculumBO.diagnostics`, or None (not recorded)."""
    warmup: tuple[tuple[int, ...], ...] = ()
    space: str | None = None
    """The search space's name (``search.space``), or None (not recorded)."""
    schedule: tuple[tuple[Any, ...], ...] = ()
    """The pick's schedule, ``(range, parameters)`` rows."""


@dataclass(frozen=True)
class RandomPick(Pick):
    """``search/random_best.json``: the random-search baseline's pick."""

    KIND: ClassVar[str] = "random_best"
    WHAT: ClassVar[str] = "the curriculum the random search picked"
    FIX: ClassVar[str] = ("move it away and rerun: the pick is recomputed from "
                          "search/journal.sqlite, whose finished trials are reused")
    KEYS: ClassVar[tuple[str, ...]] = (
        "trial", "point", "objective", "stderr", "phase", "ranked", "confirmed", "race",
        "rule")


# ---------------------------------------------------------------------- eval/summary.json
def _eval_from_v0(data: dict) -> dict:
    """``eval/summary.json`` before formats: ``{scheme: {seed: {label: summary}}}`` since the
    final comparison had seeds; the one before (``{scheme: {label: summary}}``, one agent
    per scheme, its CSVs ``eval/{scheme}_{label}.csv``) names no seed and is refused."""
    data = _dict(data, "eval/summary.json")
    for scheme, by_seed in data.items():
        for key, value in _dict(by_seed, scheme).items():
            if not str(key).isdigit():
                raise ValueError(f"{scheme}: {key!r} is not a seed (a summary of one agent "
                                 "per scheme, from before the final comparison had seeds)")
            _dict(value, f"{scheme} seed {key}")
    return data


@dataclass(frozen=True)
class EvalSummary:
    """``eval/summary.json``: each tested agent's summary per test set,
    ``agents[scheme][seed][label]`` (``{"set", "mode", **summarize(...)}``)."""

    KIND: ClassVar[str] = "eval_summary"
    FORMAT: ClassVar[int] = 1
    WHAT: ClassVar[str] = "the summary of the final evaluation"
    FIX: ClassVar[str] = "move it away and rerun: the evaluation is redone with the trained models"

    agents: Mapping[str, Mapping[int, Mapping[str, Mapping[str, Any]]]] = field(
        default_factory=dict)

    def labels(self, scheme: str, seed: int) -> Mapping[str, Mapping[str, Any]]:
        """The test sets' summaries of one agent (empty when it is not tested)."""
        return self.agents.get(scheme, {}).get(seed, {})

    def with_agent(self, scheme: str, seed: int,
                   labels: Mapping[str, Mapping[str, Any]]) -> EvalSummary:
        """This summary with ``labels`` added to (or replaced in) the agent's."""
        agents = {sc: dict(by_seed) for sc, by_seed in self.agents.items()}
        by_seed = agents.setdefault(scheme, {})
        by_seed[seed] = {**by_seed.get(seed, {}), **labels}
        return EvalSummary(agents)

    def to_json(self) -> dict:
        return {sc: {str(sd): {lb: dict(s) for lb, s in labels.items()}
                     for sd, labels in by_seed.items()} for sc, by_seed in self.agents.items()}

    @classmethod
    def from_json(cls, data: Any, format: int = 0) -> EvalSummary:
        d = migrate(cls.KIND, data, format, cls.FORMAT, {0: _eval_from_v0})
        return cls({str(sc): {int(sd): {str(lb): _dict(s, f"{sc} seed {sd} {lb}")
                                        for lb, s in _dict(labels, f"{sc} seed {sd}").items()}
                              for sd, labels in _dict(by_seed, sc).items()}
                    for sc, by_seed in _dict(d, "eval/summary.json").items()})


# --------------------------------------------------------------------- search/posterior.npz
_PAIR_KEY = re.compile(r"^mean_(\d+)_?(\d+)$")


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


def _first(arrays: Mapping[str, Any], *keys: str) -> Any:
    return next((arrays[k] for k in keys if k in arrays), None)


def _posterior_from_v0(arrays: Mapping[str, Any]) -> dict:
    """Posterior arrays before formats, as the pipeline wrote them (``X``, ``y``,
    ``bounds``; ``noise_var`` since measured noise) or as
    :func:`bocurriculum.report.study.posterior_arrays` writes them: a pair's mean as
    ``mean_ij`` or ``mean_i_j``, its axes as ``grid_ij_i``/``grid_ij_j``, ``grid_ij_<i>`` or
    ``grid_<i>``. Brought to the current names; a pair whose arrays are missing or
    inconsistent is dropped."""
    import numpy as np

    out = {k: arrays[k] for k in ("X", "y", "bounds", "noise_var") if k in arrays}
    for key in sorted(arrays):
        match = _PAIR_KEY.match(key)
        if not match:
            continue
        i, j = int(match.group(1)), int(match.group(2))
        tag = key[len("mean_"):]
        std = arrays.get(f"std_{tag}")
        gi = _first(arrays, f"grid_{tag}_i", f"grid_{tag}_{i}", f"grid_{i}")
        gj = _first(arrays, f"grid_{tag}_j", f"grid_{tag}_{j}", f"grid_{j}")
        if std is None or gi is None or gj is None:
            continue
        mean = np.asarray(arrays[key], float)
        gi, gj = np.ravel(gi).astype(float), np.ravel(gj).astype(float)
        std = np.asarray(std, float)
        if mean.shape != (len(gi), len(gj)) or std.shape != mean.shape:
            continue
        out.update({f"mean_{i}{j}": mean, f"std_{i}{j}": std, f"grid_{i}{j}_i": gi,
                    f"grid_{i}{j}_j": gj})
    return out


@dataclass(frozen=True)
class Posterior:
    """``search/posterior.npz``: the GP posterior over each pair of coordinates (the others
    held at the recommended point), with the points it was fitted to."""

    KIND: ClassVar[str] = "posterior"
    FORMAT: ClassVar[int] = 1

    pairs: tuple[PosteriorPair, ...]
    X: np.ndarray | None = None
    """The evaluated points, ``(m, d)``."""
    y: np.ndarray | None = None
    """Their objectives."""
    bounds: np.ndarray | None = None
    noise_var: np.ndarray | None = None
    """The GP's noise variance per observation."""

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The arrays of the file, in the order they are written."""
        out = {k: getattr(self, k) for k in ("X", "y", "bounds", "noise_var")
               if getattr(self, k) is not None}
        for p in self.pairs:
            i, j = p.dims
            out.update({f"mean_{i}{j}": p.mean, f"std_{i}{j}": p.std,
                        f"grid_{i}{j}_i": p.grid_i, f"grid_{i}{j}_j": p.grid_j})
        return out

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, Any], format: int = 0) -> Posterior:
        import numpy as np

        a = migrate(cls.KIND, dict(arrays), format, cls.FORMAT, {0: _posterior_from_v0})
        pairs = []
        for key in sorted(a):
            match = _PAIR_KEY.match(key)
            if not match:
                continue
            i, j = int(match.group(1)), int(match.group(2))
            mean = np.asarray(a[key], float)
            std = np.asarray(a[f"std_{i}{j}"], float)
            gi = np.ravel(a[f"grid_{i}{j}_i"]).astype(float)
            gj = np.ravel(a[f"grid_{i}{j}_j"]).astype(float)
            if mean.shape != (len(gi), len(gj)) or std.shape != mean.shape:
                raise ValueError(f"posterior pair ({i}, {j}): mean {mean.shape}, std "
                                 f"{std.shape}, axes {len(gi)} and {len(gj)}")
            pairs.append(PosteriorPair((i, j), gi, gj, mean, std))
        opt = {k: np.asarray(a[k]) for k in ("X", "y", "bounds", "noise_var") if k in a}
        return cls(tuple(pairs), **opt)


# ------------------------------------------------------------- a run's summary.json
#: The format of a training run's ``summary.json`` (:class:`bocurriculum.training.TrainResult`,
#: whose ``FORMAT`` this is; the class lives with the training run, its migrations here).
RUN_SUMMARY_FORMAT = 1


def _run_summary_from_v0(data: dict) -> dict:
    """A run's ``summary.json`` before formats: the first version's fields, then
    ``fingerprint`` (empty before fingerprints) and ``forked_episodes`` (0 before shared
    prefixes: the run trained all of its own)."""
    data = _dict(data, "summary.json")
    defaults = {"evaluations": [], "switches": [], "resumed": 0, "fingerprint": {},
                "forked_episodes": 0}
    return {**data, **{k: v for k, v in defaults.items() if k not in data}}


def run_summary_from_json(data: Any, format: int = 0) -> dict:
    """A run's ``summary.json`` of version ``format`` as the current version's fields (the
    keyword arguments of ``TrainResult``)."""
    return _dict(migrate("summary.json", data, format, RUN_SUMMARY_FORMAT,
                         {0: _run_summary_from_v0}), "summary.json")


# ------------------------------------------------------------------------------- layout
class _At:
    """A path of the study directory, relative to its root: ``layout.best`` is
    ``layout.root / "search/best.json"``."""

    def __init__(self, rel: str):
        self.rel = rel

    def __get__(self, layout: StudyLayout | None, owner: type | None = None) -> Path:
        if layout is None:
            return Path(self.rel)  # on the class: the relative path
        return layout.root / self.rel


#: The artefacts whose formats ``study.json`` records: ``{kind: (format, its layout path)}``
#: (``run_summary``: every training run's ``summary.json``).
_ARTEFACTS: dict[str, tuple[int, str]] = {
    SearchPick.KIND: (SearchPick.FORMAT, "best"),
    RandomPick.KIND: (RandomPick.FORMAT, "random_best"),
    EvalSummary.KIND: (EvalSummary.FORMAT, "eval_summary"),
    Posterior.KIND: (Posterior.FORMAT, "posterior"),
    "run_summary": (RUN_SUMMARY_FORMAT, ""),
}


class StudyLayout:
    """Where every file of the study directory ``root`` lives, and the reading and writing
    of its artefacts through their classes. Reading changes nothing; ``study.json`` is
    read-modified-written under a lock (:meth:`update_meta`), since the baselines may write
    it from a thread beside the search."""

    study_json = _At("study.json")
    runs = _At("runs")  #: final-comparison runs, ``runs/{scheme}/seed_SS/``
    search = _At("search")
    journal = _At("search/journal.sqlite")
    trials = _At("search/trials")  #: search runs, ``trials/trial_NNN/seed_SS/``
    best = _At("search/best.json")
    random_best = _At("search/random_best.json")
    posterior = _At("search/posterior.npz")
    eval = _At("eval")  #: per-episode test results, ``eval/{scheme}/seed_SS/{label}.csv``
    eval_summary = _At("eval/summary.json")
    fingerprints = _At("eval/fingerprints.json")  #: ``{scheme: {seed: the tester's}}``
    prefixes = _At("prefixes")  #: shared training prefixes (training.prefixes)
    report_md = _At("report.md")
    report_html = _At("report.html")
    figures = _At("figures")

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self._lock = threading.RLock()

    @classmethod
    def of_journal(cls, journal: str | Path) -> StudyLayout | None:
        """The layout of the study whose search journal is ``journal``
        (``STUDY/search/journal.sqlite``), or None for a journal elsewhere."""
        path = Path(journal).resolve()
        if path.parent.name == "search" and path.parent.parent.name:
            return cls(path.parent.parent)
        return None

    # ------------------------------------------------------------------ paths
    def run_dir(self, scheme: str, seed: int) -> Path:
        """The final-comparison training run of one scheme and seed."""
        return self.runs / scheme / f"seed_{seed:02d}"

    def run_summary(self, scheme: str, seed: int) -> Path:
        """Its ``summary.json``: the run is finished when it exists."""
        return self.run_dir(scheme, seed) / "summary.json"

    def run_seeds(self, scheme: str) -> dict[int, Path]:
        """``{seed: run directory}`` of a scheme's final-comparison runs, by seed."""
        return seed_dirs(self.runs / scheme)

    def trial_dir(self, trial: int) -> Path:
        return self.trials / f"trial_{trial:03d}"

    def trial_run_dir(self, trial: int, seed: int) -> Path:
        """One run of a search trial."""
        return self.trial_dir(trial) / f"seed_{seed:02d}"

    def eval_dir(self, scheme: str, seed: int) -> Path:
        """One agent's per-episode test results, ``{label}.csv``."""
        return self.eval / scheme / f"seed_{seed:02d}"

    def eval_seeds(self, scheme: str) -> dict[int, Path]:
        """``{seed: test results directory}`` of a scheme's tested agents, by seed."""
        return seed_dirs(self.eval / scheme)

    def video_of(self, scheme: str) -> Path:
        """A scheme's agent's video on a hard test track."""
        return self.eval / f"{scheme}_hard.gif"

    @property
    def video(self) -> Path:
        """The BO agent's video (the one the study records)."""
        return self.video_of("bo")

    def run_dirs(self) -> list[Path]:
        """Every final-comparison run directory (``runs/*/seed_*``), sorted."""
        return sorted(self.runs.glob("*/seed_*"))

    def trial_run_dirs(self) -> list[Path]:
        """Every search run directory (``search/trials/*/seed_*``), sorted."""
        return sorted(self.trials.glob("*/seed_*"))

    def run_summaries(self) -> Iterator[Path]:
        """The ``summary.json`` of every finished run, final-comparison and search."""
        for run in (*self.run_dirs(), *self.trial_run_dirs()):
            if (run / "summary.json").is_file():
                yield run / "summary.json"

    def schemes_found(self) -> set[str]:
        """The schemes with training runs or test results here."""
        return {d.name for sub in (self.runs, self.eval) if sub.is_dir()
                for d in sub.iterdir() if d.is_dir()}

    # ---------------------------------------------------------------- formats
    def format_of(self, kind: str) -> int:
        """The format ``study.json`` records for ``kind``; 0 (written before formats) when
        it records none, or cannot be read."""
        try:
            meta = self.read_meta()
        except (ValueError, OSError, RuntimeError):
            return 0
        return meta.format_of(kind) if meta is not None else 0

    def record_formats(self, meta: StudyMeta) -> StudyMeta:
        """``meta`` with the current format of each artefact that the study has not
        written yet (the ones written already keep theirs: recorded, or 0)."""
        new = {}
        for kind, (version, attr) in _ARTEFACTS.items():
            exists = (next(self.run_summaries(), None) is not None if kind == "run_summary"
                      else getattr(self, attr).exists())
            if kind not in meta.formats and not exists:
                new[kind] = version
        return meta.with_formats(new) if new else meta

    # --------------------------------------------------------------- study.json
    def _load(self, path: Path, what: str, fix: str, parse: Callable[[Any], Any]) -> Any:
        if not path.exists():
            return None
        data = read_json(path, what, fix)  # ResumeError when cut off or not JSON
        try:
            return parse(data)
        except (KeyError, TypeError, ValueError) as err:
            reason = f"missing {err}" if isinstance(err, KeyError) else str(err)
            raise ConfigError(f"{path} ({what}) does not hold what it should ({reason}); "
                              f"{fix}") from None

    def read_meta(self) -> StudyMeta | None:
        """``study.json``, or None when there is none.

        Raises:
            ResumeError: if it is cut off or not JSON; ConfigError: if it is not a study's.
        """
        return self._load(self.study_json, StudyMeta.WHAT, StudyMeta.FIX, StudyMeta.from_json)

    def write_meta(self, meta: StudyMeta) -> None:
        with self._lock:
            write_json_atomic(self.study_json, meta.to_json())

    def update_meta(self, change: Callable[[StudyMeta | None], StudyMeta | None]
                    ) -> StudyMeta | None:
        """Read ``study.json`` (None when missing), apply ``change``, and write what it
        returns (nothing for None) when that differs from the file, all under the layout's
        lock; returns it."""
        with self._lock:
            raw = (read_json(self.study_json, StudyMeta.WHAT, StudyMeta.FIX)
                   if self.study_json.exists() else None)
            meta = self.read_meta()
            new = change(meta)
            if new is not None and new.to_json() != raw:
                write_json_atomic(self.study_json, new.to_json())
            return new

    # ----------------------------------------------------------- the artefacts
    def _read_kind(self, cls, path: Path):
        return self._load(path, cls.WHAT, cls.FIX,
                          lambda d: cls.from_json(d, self.format_of(cls.KIND)))

    def read_best(self) -> SearchPick | None:
        """``search/best.json``, or None when the search has not picked yet."""
        return self._read_kind(SearchPick, self.best)

    def write_best(self, pick: SearchPick) -> None:
        write_json_atomic(self.best, pick.to_json())

    def read_random_best(self) -> RandomPick | None:
        """``search/random_best.json``, or None."""
        return self._read_kind(RandomPick, self.random_best)

    def write_random_best(self, pick: RandomPick) -> None:
        write_json_atomic(self.random_best, pick.to_json())

    def read_eval_summary(self) -> EvalSummary | None:
        """``eval/summary.json``, or None before the first agent is tested."""
        return self._read_kind(EvalSummary, self.eval_summary)

    def write_eval_summary(self, summary: EvalSummary) -> None:
        write_json_atomic(self.eval_summary, summary.to_json())

    def read_posterior(self) -> Posterior | None:
        """``search/posterior.npz``, or None.

        Raises:
            ConfigError: if it cannot be read or holds inconsistent arrays.
        """
        import numpy as np

        if not self.posterior.exists():
            return None
        try:
            with np.load(self.posterior) as data:
                arrays = {k: np.asarray(data[k]) for k in data.files}
            return Posterior.from_arrays(arrays, self.format_of(Posterior.KIND))
        except (OSError, KeyError, ValueError, TypeError) as err:
            raise ConfigError(f"{self.posterior} (the GP posterior of the search) cannot be "
                              f"read ({err}); move it away: only the report's figure needs "
                              "it") from None

    def write_posterior(self, posterior: Posterior) -> None:
        import numpy as np

        np.savez(self.posterior, **posterior.to_arrays())

    def check(self) -> None:
        """Read every artefact a rerun reads back (``study.json``, the picks, the test
        summary) through its class: a damaged one fails here, with its name and what to do.

        Raises:
            ResumeError: for a file cut off or not JSON; ConfigError: for one that does not
                hold what it should.
        """
        self.read_meta()
        self.read_best()
        self.read_random_best()
        self.read_eval_summary()


def seed_dirs(path: Path) -> dict[int, Path]:
    """``{seed: path/seed_SS}`` of the seed directories under ``path``, by seed."""
    out = {}
    if path.is_dir():
        for d in sorted(path.iterdir()):
            m = _SEED_DIR.match(d.name)
            if m and d.is_dir():
                out[int(m.group(1))] = d
    return out
