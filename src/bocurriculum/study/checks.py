"""Checks of a study's finished runs that stop it before its report says something false.

Two ways a family's env can silently train something else than the budget says: episodes that
run much longer than the nominal length the budget is sized by (a run then trains a fraction
of its episodes, and a curriculum counted in episodes never reaches its later stages), and
parameters that never reach the env (every scheme then trains the same episodes). Both fail
here in one line saying why and how to fix it, after the step that trained the runs; the runs
stay on disk, and a rerun with the fix starts a new study.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

from bocurriculum.artefacts import StudyLayout
from bocurriculum.config import StudyConfig
from bocurriculum.errors import ConfigError
from bocurriculum.training import TrainResult


def _summaries(layout: StudyLayout):
    """Every finished run of the study (final comparison, then search) and its summary."""
    version = layout.format_of("run_summary")
    for summary in layout.run_summaries():
        yield summary.parent, TrainResult.load(summary.parent, version)


def short_runs(cfg: StudyConfig, study_dir: str | Path) -> list[tuple[Path, int]]:
    """The finished runs of ``study_dir`` that trained fewer than half their nominal
    episodes (``train.episodes``), with their episode counts."""
    nominal = cfg.train.episodes
    return [(run, int(s.episodes)) for run, s in _summaries(StudyLayout(study_dir))
            if int(s.episodes) * 2 < nominal]


def _trace(run_dir: Path) -> tuple[tuple[str, str], ...]:
    with open(run_dir / "episodes.csv", newline="") as f:
        return tuple((r["return"], r["length"]) for r in csv.DictReader(f))


def identical_schemes(study_dir: str | Path, schemes) -> tuple[int, list[str]] | None:
    """``(seed, schemes)`` where two or more schemes of different curricula trained, with the
    same seed, exactly the same episodes (returns and lengths), every one of them; None when
    they differ (or fewer than two finished runs share a seed)."""
    layout = StudyLayout(study_dir)
    version = layout.format_of("run_summary")
    by_seed: dict[int, dict[str, Path]] = {}
    for scheme in schemes:
        for seed, run in layout.run_seeds(scheme).items():
            if layout.run_summary(scheme, seed).exists():
                by_seed.setdefault(seed, {})[scheme] = run
    for seed, of_seed in sorted(by_seed.items()):
        curricula = {json.dumps(TrainResult.load(r, version).curriculum, sort_keys=True)
                     for r in of_seed.values()}
        if len(of_seed) < 2 or len(curricula) < 2:
            continue
        if len({_trace(r) for r in of_seed.values()}) == 1:
            return seed, sorted(of_seed)
    return None


def check_runs(cfg: StudyConfig, study_dir: str | Path) -> None:
    """Fail in one line when a finished run trained fewer than half its nominal episodes, or
    when the final comparison's schemes trained identical episodes.

    Raises:
        ConfigError: naming the run (or the schemes), why, and how to fix it.
    """
    family = cfg.family
    short = short_runs(cfg, study_dir)
    if short:
        run, episodes = short[0]
        steps = family.episode_steps(cfg.env)
        fix = ("set env.max_steps to the env's real episode length, or count the curricula "
               "in timesteps (train.unit = 'timesteps')")
        if family.time_limit == "own":
            fix = (f"family {family.name!r} keeps its env's own time limit (time_limit = "
                   "'own'): drop that to let the package end episodes there, or " + fix)
        raise ConfigError(
            f"{run} trained {episodes} of its {cfg.train.episodes} nominal episodes (fewer than "
            f"half; {len(short)} run(s) in all): its episodes run longer than the "
            f"{steps} agent steps (env.max_steps / env.frame_skip) that size the budget, so "
            f"the budget is not what it says; {fix}")
    same = identical_schemes(study_dir, cfg.study.schemes)
    if same:
        seed, schemes = same
        how = ("passes a stage's parameters as reset(options=...)" if family.apply == "reset"
               else "builds the env with a stage's parameters as constructor arguments")
        raise ConfigError(
            f"schemes {schemes} trained identical episodes with seed {seed} (every return and "
            f"length), though their curricula differ: the parameters never changed what the "
            f"env does; family {family.name!r} {how} (apply = {family.apply!r}): make the env "
            "read them (the study's probe names a parameter that changes nothing)")
