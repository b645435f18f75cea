"""The search step: the BO curriculum search and the confirmation of its pick
(``search/best.json``, :class:`~bocurriculum.artefacts.SearchPick`; ``posterior.npz``,
:class:`~bocurriculum.artefacts.Posterior`), and the random-search baseline on the same
journal (``search/random_best.json``, :class:`~bocurriculum.artefacts.RandomPick`). Every
trial is a :class:`~bocurriculum.study.trial.CurriculumTrial` on the study's executor; the
loop itself is :mod:`bocurriculum.search.loop`.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from bocurriculum.artefacts import Posterior, PosteriorPair, RandomPick, SearchPick
from bocurriculum.study.record import StudyRecord, count_rows
from bocurriculum.study.trial import CurriculumTrial


class SearchStep(StudyRecord):
    """The BO search, its confirmation, and random search."""

    def random_search(self) -> RandomPick | None:
        """The random-search baseline, on the search's journal: the BO search's warm-up
        trials, then ``n_trials`` feasible points drawn uniformly (as many as BO's; seeded by
        ``train.seed``), each with the search's seeds, a trial that fails for good replaced by
        the next point drawn (as BO replaces its own). Its top ``confirm_top`` by observed
        mean are confirmed with the confirmation seeds (a point the BO confirmation already
        trained with them is reused, not retrained), and the best confirmed mean wins.
        Writes ``search/random_best.json``."""
        if "random" not in self.cfg.study.schemes:
            return None
        from bocurriculum.search.journal import Journal
        from bocurriculum.search.loop import (
            rank_by_observed,
            run_confirmation,
            run_random_search,
        )
        from bocurriculum.search.space import random_points

        cfg, s = self.cfg, self.cfg.search
        sdir = self.layout.search
        if self.layout.random_best.exists():
            self.say("random search: done before, reused")
            return self.layout.read_random_best()
        bounds = cfg.search_space.bounds()
        warm = cfg.search_space.warmup(s.n_warmup)
        plan = cfg.seed_plan()
        objective = CurriculumTrial(cfg.to_dict(), str(sdir))

        def draw(n: int) -> list[list[int]]:
            return random_points(bounds, n, cfg.train.seed, exclude=warm)

        t0, since = time.perf_counter(), time.time()
        common = {"parallel": self.width, "max_retries": s.max_retries,
                  "progress": self.progress, "status": self._trial_status(objective),
                  "files_root": sdir}
        with Journal(self.layout.journal) as journal, self._executor() as ex:
            trials = run_random_search(objective, journal, ex, draw, s.n_trials,
                                       plan.search, **common)
            pool = journal.completed("warmup") + [t for t in trials if t.status == "done"]
            ranked = rank_by_observed(pool)
            if not ranked:
                raise RuntimeError("random search finished without a successful trial")
            chosen, confirmed, raced = ranked[0], [], None
            if s.confirm_top and s.race_seeds:
                top = [list(t.point) for t in ranked[: s.confirm_top]]
                raced, chosen = self._race(objective, journal, ex, top,
                                           ("random-confirm", "random-race"), common)
                confirmed = journal.trials(phase="random-confirm")
            elif s.confirm_top:
                top = [list(t.point) for t in ranked[: s.confirm_top]]
                first = list(plan.confirm[:s.confirm_seeds])
                bo_confirmed = {tuple(t.point): t for t in journal.trials(phase="confirm")
                                if list(t.seeds) == first}
                new = [p for p in top if tuple(p) not in bo_confirmed]
                mine = run_confirmation(objective, journal, ex, new, first,
                                        phase="random-confirm", **common)
                by_point = {**bo_confirmed, **{tuple(t.point): t for t in mine}}
                confirmed = [by_point[tuple(p)] for p in top]
                done = [t for t in confirmed if t.status == "done"]
                if not done:
                    raise RuntimeError("every random-search confirmation trial failed; see "
                                       "the journal")
                # the best confirmed mean; ties: the higher ranked by observed mean
                chosen = max(done, key=lambda t: (t.objective, -top.index(list(t.point))))
            busy = self._journal_busy(journal, since)
            self._check_journal(journal)
        self._timing("random search", time.perf_counter() - t0, busy)
        best = RandomPick(
            trial=chosen.id, point=tuple(chosen.point), objective=chosen.objective,
            stderr=chosen.stderr, phase=chosen.phase,
            ranked=tuple({"trial": t.id, "point": list(t.point), "mean": t.objective,
                          "stderr": t.stderr} for t in ranked),
            confirmed=tuple({"trial": t.id, "point": list(t.point), "mean": t.objective,
                             "stderr": t.stderr, "values": list(t.values),
                             "status": t.status, "phase": t.phase} for t in confirmed),
            race=raced,
            rule=(f"raced against the {s.incumbent} curriculum like BO's" if raced
                  else f"best confirmed mean among the top {s.confirm_top} by observed "
                  "mean" if s.confirm_top else "highest observed mean"))
        self.layout.write_random_best(best)
        return best

    def search(self) -> SearchPick:
        """The BO curriculum search and the confirmation of its pick; writes
        ``search/best.json`` and ``posterior.npz``."""
        from bocurriculum.search.journal import Journal
        from bocurriculum.search.loop import (
            distinct_top,
            run_confirmation,
            run_search,
            select_confirmed,
        )

        cfg, s = self.cfg, self.cfg.search
        setting = cfg.setting_obj
        sdir = self.layout.search
        sdir.mkdir(parents=True, exist_ok=True)
        if self.layout.best.exists():
            self.say("search: done before, reused")
            return self.layout.read_best()
        space = cfg.search_space
        bounds = space.bounds()
        optimizer = self._optimizer(setting, bounds)
        warm = space.warmup(s.n_warmup)
        plan = cfg.seed_plan()
        t0, since = time.perf_counter(), time.time()
        objective = CurriculumTrial(cfg.to_dict(), str(sdir))
        d = cfg.to_dict()
        with Journal(self.layout.journal) as journal, self._executor() as ex:
            result = run_search(
                objective, optimizer, journal, ex, warm, s.n_trials, seeds=plan.search,
                first_seeds=plan.first, batch=s.batch, parallel=self.width,
                max_retries=s.max_retries, progress=self.progress,
                # train.callbacks watch (not part of the identity): a study resumed with
                # other callbacks is the same search; train.unit's default is left out, as
                # in journals written before it
                config={"train": {k: v for k, v in d["train"].items() if k != "callbacks"
                                  and (k, v) != ("unit", "episodes")},
                        "ppo": d["ppo"], "env": d["env"],
                        "objective": s.objective, "objective_k": s.objective_k,
                        "final_eval_episodes": s.final_eval_episodes, "model": cfg.eval.model,
                        "policy_mode": cfg.eval.policy_mode},
                status=self._trial_status(objective), files_root=sdir,
            )
            if result.best is None:
                raise RuntimeError("the search finished without a single successful trial")
            ranked = [{"trial": t.id, "point": list(t.point), "posterior_mean": m,
                       "mean": t.objective, "stderr": t.stderr} for t, m in result.ranked]
            until = time.time()
            self._timing("search", time.perf_counter() - t0,
                         self._journal_busy(journal, since, until))
            t0 = time.perf_counter()
            chosen = result.best
            confirmed: list[dict] = []
            raced = None
            if s.confirm_top:
                top = [list(t.point) for t, _ in distinct_top(
                    result.ranked, s.confirm_top, s.confirm_spacing, result.length_scales)]
                first = plan.confirm[:s.confirm_seeds]
                common = {"parallel": self.width, "max_retries": s.max_retries,
                          "progress": self.progress, "status": self._trial_status(objective),
                          "files_root": sdir}
                if s.race_seeds:
                    raced, pick = self._race(objective, journal, ex, top, ("confirm", "race"),
                                             common)
                    trials = journal.trials(phase="confirm")
                else:
                    trials = run_confirmation(objective, journal, ex, top, first, **common)
                    pick = select_confirmed(trials)
                confirmed = [{"trial": t.id, "point": list(t.point), "mean": t.objective,
                              "stderr": t.stderr, "values": list(t.values),
                              "status": t.status} for t in trials]
                if pick is None:
                    raise RuntimeError("every confirmation trial failed; see the journal")
                chosen = pick
                self._timing("confirmation", time.perf_counter() - t0,
                             self._journal_busy(journal, until))
            done = [t for t in journal.completed() if t.phase in ("warmup", "bo")]
            self._check_journal(journal)
        self._save_posterior(bounds, setting, done)
        best = SearchPick(
            trial=chosen.id, point=tuple(chosen.point), objective=chosen.objective,
            stderr=chosen.stderr, phase=chosen.phase,
            recommended=ranked[0], ranked=tuple(ranked), confirmed=tuple(confirmed),
            diagnostics=result.diagnostics,
            race=raced,
            warmup=tuple(tuple(p) for p in warm),
            space=s.space,
            schedule=tuple(tuple(r) for r in space.curriculum(list(chosen.point)).table()),
            rule=(f"raced against the {s.incumbent} curriculum: the top "
                  f"{s.confirm_top} distinct by GP posterior mean on "
                  f"{list(self.cfg.race_rounds())} common fresh seeds, a candidate "
                  "resolved worse dropped after each round, the best mean paired "
                  "difference picked" if s.race_seeds and s.confirm_top else
                  "best confirmed mean among the top "
                  f"{s.confirm_top} distinct (spacing {s.confirm_spacing:g} length "
                  "scales) by GP posterior mean" if s.confirm_top else
                  "highest GP posterior mean among the told points"))
        self.layout.write_best(best)
        return best

    def _race(self, objective, journal, ex, top, phases: tuple[str, str], common: dict):
        """Race ``top`` against the incumbent (bocurriculum.study.race) on the confirmation
        seeds: the race's record and the trial of its pick."""
        from bocurriculum.search.loop import run_confirmation
        from bocurriculum.study.race import PHASES, race

        def run_round(points, seeds, phase):
            return run_confirmation(objective, journal, ex, points, seeds, phase=phase,
                                    by_seeds=phase.endswith("race"), **common)

        record = race(run_round, journal, top, self.cfg.search_space.point_of(self.cfg.search.incumbent),
                      self.cfg.seed_plan().confirm, self.cfg.race_rounds(), phases, PHASES)
        record["incumbent_scheme"] = self.cfg.search.incumbent
        # the pick's trial: of this race's own phases first (it may have been trained by BO's)
        order = [*phases, *(p for p in PHASES if p not in phases)]
        trial = next((t for p in order for t in journal.trials(phase=p)
                      if list(t.point) == record["pick"] and t.status == "done"), None)
        if trial is None:
            return record, None
        return record, dataclasses.replace(trial, objective=record["mean"])

    def _trial_status(self, objective: CurriculumTrial):
        """Episodes done by each running run, for the search's progress bar."""
        budget = self.cfg.train.episodes

        def status(keys: list[tuple[int, int]]) -> str:
            return ", ".join(
                f"#{i}/s{sd} {count_rows(objective.run_dir(i, sd) / 'episodes.csv')}/{budget}"
                for i, sd in keys)

        return status

    def _optimizer(self, setting, bounds):
        """The BO optimiser of this study's configuration (fresh, no observations)."""
        from bocurriculum.search.optimizer import CurriculumBO

        s = self.cfg.search
        lam = setting.ucb_lambda if s.ucb_lambda is None else s.ucb_lambda
        return CurriculumBO(
            bounds, self.cfg.search_space.length_scales(),
            ucb_lambda=lam, seed=self.cfg.train.seed,
            fit_length_scales=s.fit_length_scales, prior_mean=s.prior_mean,
            seed_model=s.seed_model,
        )

    def _save_posterior(self, bounds, setting, done, n: int = 40) -> None:
        """GP posterior over each pair of changepoints (the others at the best point)."""
        from bocurriculum.search.loop import fit_optimizer
        from bocurriculum.search.posterior import posterior_grid

        opt = fit_optimizer(self._optimizer(setting, bounds), done)
        d = len(bounds)
        pairs = []
        for i in range(d):
            for j in range(i + 1, d):
                g = posterior_grid(opt, (i, j), n=n)  # others fixed at the recommended point
                pairs.append(PosteriorPair((i, j), g.axis_i, g.axis_j, g.mean, g.std))
        self.layout.write_posterior(Posterior(
            tuple(pairs), X=np.array([t.point for t in done], dtype=float),
            y=np.array([t.objective for t in done], dtype=float),
            bounds=np.array(bounds, dtype=float), noise_var=opt.noise_var))
