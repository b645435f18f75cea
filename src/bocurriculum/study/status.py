"""Where a study stands (``bocurriculum status DIR``), read from its files and its journal
without changing anything, so it works while the study runs. The files are read through
their classes (:mod:`bocurriculum.artefacts`), as the study and the report read them."""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

from bocurriculum.artefacts import StudyLayout
from bocurriculum.config import SCHEME_LABELS, SCHEME_NAMES, from_dict
from bocurriculum.errors import BocurriculumError


@dataclass
class StudyStatus:
    """What :func:`study_status` found."""

    root: Path
    preset: str
    setting: str
    schemes: list[str]
    reference: str
    episodes: int
    parallel: int
    final: dict[str, dict[str, int]] = field(default_factory=dict)
    """scheme -> {"done", "running", "left"} final-comparison runs."""
    episodes_in_flight: int = 0
    """Episodes the unfinished final runs have logged."""
    search: dict[str, dict[str, int]] = field(default_factory=dict)
    """phase -> {status: trials}."""
    best: dict | None = None
    """The best done search trial so far: id, point, mean, stderr, seeds."""
    tests_done: bool = False
    agents_tested: int = 0
    run_seconds: list[float] = field(default_factory=list)
    """Wall seconds of the finished training runs (final and search)."""
    runs_left: float = 0.0
    """Training runs left, unfinished ones counted by the share they still have to go."""
    family: str = "carracing"
    """The study's env family."""

    @property
    def seconds_left(self) -> float | None:
        """Training time left at the measured mean run time, ``parallel`` at once (None
        before any run finished)."""
        if not self.run_seconds:
            return None
        mean = sum(self.run_seconds) / len(self.run_seconds)
        return self.runs_left * mean / max(1, self.parallel)


def _rows(path: Path) -> int:
    try:
        with path.open(newline="") as f:
            return max(0, sum(1 for _ in csv.reader(f)) - 1)
    except OSError:
        return 0


def _wall(run_dir: Path, version: int) -> float | None:
    """The wall seconds of a finished run (None when its summary cannot be read)."""
    from bocurriculum.training import TrainResult

    try:
        return float(TrainResult.load(run_dir, version).wall_seconds)
    except (OSError, ValueError, RuntimeError, TypeError):
        return None


def study_status(root: str | Path) -> StudyStatus:
    """Read the state of the study in ``root``.

    Raises:
        BocurriculumError: if ``root`` holds no study (no ``study.json``).
    """
    root = Path(root)
    layout = StudyLayout(root)
    path = layout.study_json
    if not path.is_file():
        raise BocurriculumError(f"{str(root)!r} holds no study (no study.json); pass the "
                                "directory of `bocurriculum run --out DIR`")
    try:
        meta = layout.read_meta()
        cfg = from_dict(meta.config)
    except (OSError, ValueError, KeyError, TypeError, RuntimeError) as err:
        raise BocurriculumError(f"{path} is not a readable study configuration ({err})") from err
    found = [d.name for d in sorted(layout.runs.glob("*")) if d.is_dir()]
    schemes = [s for s in SCHEME_NAMES if s in (meta.schemes or found)]
    st = StudyStatus(root, cfg.preset, cfg.setting, schemes, meta.reference,
                     cfg.train.episodes, int(meta.parallel or cfg.search.parallel),
                     family=cfg.family.name)
    eps = cfg.train.episodes
    final = cfg.seed_plan().final
    version = meta.format_of("run_summary")
    # the final comparison's later rounds (study.json's rounds): their seeds once begun
    cap = max([len(final), *meta.rounds])
    later = [sd for sd in range(final[-1] + 1, final[0] + cap)
             if any(layout.run_dir(sc, sd).exists() for sc in schemes)]
    for sc in schemes:
        counts = {"done": 0, "running": 0, "left": 0}
        for seed in (*final, *later):
            run = layout.run_dir(sc, seed)
            if layout.run_summary(sc, seed).exists():
                counts["done"] += 1
                wall = _wall(run, version)
                if wall is not None:
                    st.run_seconds.append(wall)
            elif (run / "episodes.csv").exists():
                counts["running"] += 1
                logged = min(_rows(run / "episodes.csv"), eps)
                st.episodes_in_flight += logged
                st.runs_left += 1 - logged / eps
            else:
                counts["left"] += 1
                st.runs_left += 1
        st.final[sc] = counts
    journal = layout.journal
    if journal.exists():
        from bocurriculum.search.journal import Journal

        with Journal(journal, read_only=True) as j:
            trials = j.trials()
        for t in trials:
            by = st.search.setdefault(t.phase, {})
            by[t.status] = by.get(t.status, 0) + 1
            for r in t.runs:
                if r.status == "done" and r.duration is not None:
                    st.run_seconds.append(float(r.duration))
                elif r.status in ("pending", "running"):
                    st.runs_left += 1
        done = [t for t in trials if t.phase in ("warmup", "bo") and t.status == "done"]
        if done:
            b = max(done, key=lambda t: t.objective)
            st.best = {"trial": b.id, "point": list(b.point), "mean": b.objective,
                       "stderr": b.stderr, "seeds": len(b.seeds), "phase": b.phase}
    st.tests_done = layout.eval_summary.exists()
    st.agents_tested = len({p.parent for p in layout.eval.glob("*/seed_*/*.csv")})
    return st


def format_status(st: StudyStatus) -> str:
    """The status as the command prints it."""
    lines = [(f"study {st.root}: family {st.family}, preset {st.preset}, setting {st.setting}, "
             f"{st.episodes} episodes per run, {st.parallel} at once")]
    if st.schemes:
        ref = f" (compared with {SCHEME_LABELS.get(st.reference, st.reference)})" \
            if st.reference else ""
        lines.append(f"schemes: {', '.join(st.schemes)}{ref}")
    lines.append("final training runs:")
    for sc, c in st.final.items():
        lines.append(f"  {SCHEME_LABELS.get(sc, sc):32s} {c['done']} done, {c['running']} "
                     f"running or interrupted, {c['left']} left")
    if st.episodes_in_flight:
        lines.append(f"  unfinished runs have logged {st.episodes_in_flight:,} episodes")
    if st.search:
        lines.append("search trials:")
        for phase, by in st.search.items():
            parts = ", ".join(f"{n} {s}" for s, n in sorted(by.items()))
            lines.append(f"  {phase:16s} {parts}")
    if st.best is not None:
        b = st.best
        lines.append(f"best trial so far: #{b['trial']} {b['point']} ({b['phase']}), mean "
                     f"{b['mean']:.1f} +- {b['stderr']:.1f} over {b['seeds']} seeds")
    lines.append("tests: " + ("done (eval/summary.json)" if st.tests_done else
                              f"{st.agents_tested} agents tested so far"))
    left = st.seconds_left
    if st.runs_left == 0:
        lines.append("training: nothing left")
    elif left is None:
        lines.append(f"training: {st.runs_left:.1f} runs left; no run has finished yet, so no "
                     "time estimate")
    else:
        lines.append(f"training: {st.runs_left:.1f} runs left, about {left / 60:.0f} min at "
                     f"{sum(st.run_seconds) / len(st.run_seconds):.0f} s per run (mean of "
                     f"{len(st.run_seconds)} finished), {st.parallel} at once; tests and "
                     "report not counted")
    return "\n".join(lines)
