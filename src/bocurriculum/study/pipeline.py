"""The paper's whole study, resumable step by step.

``run_study`` trains PPO-Default and the manual curriculum with ``eval.seeds`` fresh training
seeds each, runs the BO curriculum search (replicated trials), retrains its top candidates
with fresh seeds to confirm the pick, trains the confirmed BO curriculum with the same fresh
seeds as the baselines while it tests every (scheme, seed) agent on the same test episodes
(one batch of units on the executor's slots), and writes the report with run-level
statistics. Each step leaves its results in the study directory and is skipped when they
are there, so rerunning the same command continues where it stopped. The directory's layout
and what each of its files holds are :mod:`bocurriculum.artefacts`'s
(:class:`~bocurriculum.artefacts.StudyLayout`, one class per artefact).

Seeds (:meth:`StudyConfig.seed_plan`): the search, the confirmation and the final comparison
use disjoint training seeds, all below the evaluation seeds; scores for selection only ever
see validation episodes, and the test episodes are used once, at the end.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from bocurriculum.config import StudyConfig
from bocurriculum.executors import local as _local_executor
from bocurriculum.study.baselines import _train_scheme  # noqa: F401 - a worker entry point
from bocurriculum.study.checks import check_runs
from bocurriculum.study.final import FinalStep
from bocurriculum.study.schemes import default_curriculum  # noqa: F401 - re-exported
from bocurriculum.study.search_step import SearchStep

#: Modules the local executor's fork server imports once, so that workers start with the
#: training stack loaded (``torch._dynamo`` is what torch's optimisers import on first use,
#: ~1.4 s); the family adds its env's (:func:`preload_modules`).
PRELOAD = ("bocurriculum.study.pipeline", "bocurriculum.search.loop", "stable_baselines3",
           "torch._dynamo")


def preload_modules(cfg: StudyConfig) -> tuple[str, ...]:
    """What the study's workers import once, in the fork server: :data:`PRELOAD` and the
    family's own (``EnvFamily.preload``; CarRacing's renderer only for pixel observations)."""
    family = cfg.env.family_obj
    return (*PRELOAD, *(family.preload(cfg.env) if family.preload else ()))


def start_workers(cfg: StudyConfig) -> None:
    """Register the study's modules with the local executor's fork server and start it in the
    background (it loads them while the driver plans); nothing for Ray."""
    _local_executor.preload(*preload_modules(cfg))
    if cfg.search.executor == "local":
        _local_executor.start_server()



class Study(SearchStep, FinalStep):
    """A study directory and the steps that fill it, one module each:
    :mod:`~bocurriculum.study.record` (the directory, identity, fingerprints, timings),
    :mod:`~bocurriculum.study.baselines` (the fixed schemes' runs),
    :mod:`~bocurriculum.study.search_step` (BO, its confirmation, random search) and
    :mod:`~bocurriculum.study.final` (the searched schemes' runs, the tests, the video);
    the report is :mod:`bocurriculum.report`."""

    def report(self) -> dict:
        from bocurriculum.report.build import build_report

        return build_report(self.dir)


def run_study(cfg: StudyConfig, out: str | Path, progress: bool = True,
              validated: bool = False, callbacks: Sequence[Any] = ()) -> Path:
    """Run (or resume) the whole study into ``out``; returns the report path.
    ``validated``: the caller has run ``Study(cfg, out).validate()`` already.
    ``callbacks``: Stable-Baselines3 callback classes (or ``"module:Class"`` references)
    added to ``cfg.train.callbacks``: every training run of the study makes its own instance
    (:mod:`bocurriculum.training.callbacks`).

    The config's numerics are pinned first (:func:`bocurriculum.numerics.apply`), so that the
    workers start with them; in this process they hold only where NumPy and torch were not
    loaded yet (else its fingerprint says ``portable-late``: docs/numerics.md)."""
    from bocurriculum import numerics

    numerics.apply(cfg.train.numerics)
    if callbacks:
        from bocurriculum.training.callbacks import callback_spec

        specs = tuple(callback_spec(c, f"callbacks[{i}]") for i, c in enumerate(callbacks))
        cfg = replace(cfg, train=replace(cfg.train, callbacks=(*cfg.train.callbacks, *specs)))
        validated = False  # they load here, before any work
    start_workers(cfg)
    study = Study(cfg, out, progress)
    study.open(validate=not validated)
    with study.baselines_beside_search():
        if "bo" in cfg.study.schemes:
            study.search()
    check_runs(cfg, study.dir)  # budgets and parameters that reach the env, before more work
    if "bo" in cfg.study.schemes:  # random search requires bo (its warm-up and journal)
        study.random_search()
    study.final()
    while (seeds := study.next_round()) is not None:  # more paired seeds, in rounds
        study.final_seeds, study.round = seeds, study.round + 1
        study.baselines()
        study.final()
    if study.video_skipped:  # None when the study wants no video
        study.say(f"video skipped: {study.video_skipped}")
    else:
        try:
            study.video()
        except Exception as err:  # noqa: BLE001 - the results are complete without it
            study.say(f"video skipped: recording it failed ({type(err).__name__}: {err}); "
                      "every result and the report are complete")
    from bocurriculum.training.prefixes import saving

    runs, held, forked = saving(study.dir)
    if forked:
        study.say(f"shared training prefixes: {forked:,} of {held:,} episodes ({forked / held:.1%}) "
                  f"over {runs} runs were forked, not trained again")
    check_runs(cfg, study.dir)  # and the final runs', before the report says anything
    paths = study.report()
    return Path(paths.get("report.md", study.dir / "report.md"))
