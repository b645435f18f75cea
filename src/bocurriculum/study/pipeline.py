"""The paper's whole study, resumable step by step.

``run_study`` trains PPO-Default and the manual curriculum with ``eval.seeds`` fresh training
seeds each, runs the BO curriculum search (replicated trials), retrains its top candidates
with fresh seeds to confirm the pick, trains the confirmed BO curriculum with the same fresh
seeds as the baselines while it tests every (scheme, seed) agent on the same test episodes
(one batch of units on the executor's slots), and writes the report with run-level
statistics. Each step leaves its results in the study directory and is skipped when they
are there, so rerunning the same command continues where it stopped::

    STUDY/study.json                 the configuration (a different one is refused), timings
    STUDY/runs/{scheme}/seed_SS/     final-comparison training runs (default, manual, bo)
    STUDY/search/                    journal.sqlite, trials/, best.json, posterior.npz
    STUDY/eval/{scheme}/seed_SS/     {set}.csv per-episode test results
    STUDY/eval/summary.json          {scheme: {seed: {set: summary}}}; bo_hard.gif
    STUDY/report.md, report.html, figures/

Seeds (:meth:`StudyConfig.seed_plan`): the search, the confirmation and the final comparison
use disjoint training seeds, all below the evaluation seeds; scores for selection only ever
see validation episodes, and the test episodes are used once, at the end.
"""

from __future__ import annotations

from pathlib import Path

from bocurriculum.config import StudyConfig
from bocurriculum.executors import local as _local_executor
from bocurriculum.study.baselines import _train_scheme  # noqa: F401 - a worker entry point
from bocurriculum.study.final import FinalStep
from bocurriculum.study.schemes import default_curriculum  # noqa: F401 - re-exported
from bocurriculum.study.search_step import SearchStep

#: Modules the local executor's fork server imports once, so that workers start with the
#: training stack loaded (``torch._dynamo`` is what torch's optimisers import on first use,
#: ~1.4 s; the env module brings Box2D and the compiled kernels of ``envs.kernels``, ~0.7 s
#: from Numba's cache).
PRELOAD = (
    "bocurriculum.study.pipeline", "bocurriculum.search.loop", "bocurriculum.envs.car_racing",
    "bocurriculum.envs.render", "stable_baselines3", "torch._dynamo",
)
_local_executor.preload(*PRELOAD)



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
              validated: bool = False) -> Path:
    """Run (or resume) the whole study into ``out``; returns the report path.
    ``validated``: the caller has run ``Study(cfg, out).validate()`` already."""
    study = Study(cfg, out, progress)
    study.open(validate=not validated)
    with study.baselines_beside_search():
        if "bo" in cfg.study.schemes:
            study.search()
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
    paths = study.report()
    return Path(paths.get("report.md", study.dir / "report.md"))
