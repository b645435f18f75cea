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

import contextlib
import json
import math
import threading
import time
from pathlib import Path

import numpy as np

from bocurriculum.config import StudyConfig, from_dict
from bocurriculum.curriculum import PAPER_EPISODES, get_setting
from bocurriculum.errors import ConfigError, ResumeError
from bocurriculum.evaluation import SETTING_SETS, episode_specs, evaluate, summarize, write_csv
from bocurriculum.executors import local as _local_executor
from bocurriculum.study.estimate import BESIDE_STEP, beside_search_width
from bocurriculum.study.schemes import (  # noqa: F401 - default_curriculum: re-exported
    SCHEMES,
    default_curriculum,
    scheme_curriculum,
)
from bocurriculum.study.trial import CurriculumTrial, model_file, shipped_files
from bocurriculum.training import ModelPolicy, TrainResult, train
from bocurriculum.training.run import result_identity, strip_not_results
from bocurriculum.utils import atomic_path, write_json_atomic

#: Modules the local executor's fork server imports once, so that workers start with the
#: training stack loaded (``torch._dynamo`` is what torch's optimisers import on first use,
#: ~1.4 s; the env module brings Box2D and the compiled kernels of ``envs.kernels``, ~0.7 s
#: from Numba's cache).
PRELOAD = (
    "bocurriculum.study.pipeline", "bocurriculum.search.loop", "bocurriculum.envs.car_racing",
    "bocurriculum.envs.render", "stable_baselines3", "torch._dynamo",
)
_local_executor.preload(*PRELOAD)


def warmup_design(setting, budget: int, n: int, space: str = "changepoints"
                  ) -> list[list[int]]:
    """The warm-up points: in the changepoints space the authors' five (scaled to the budget)
    where the setting has them and ``n == 5`` (they include the manual curriculum), else
    ``n`` points evenly spaced along the diagonal of the bounds; in the fractions space
    points spread over the simplex of shares (``Setting.fractions_warmup``)."""
    from bocurriculum.search.space import is_feasible, validate_bounds, warmup_points

    if space == "fractions":
        return setting.fractions_warmup(n, budget)

    bounds = setting.space_bounds(space, budget)
    if space == "changepoints" and setting.warmup and n == len(setting.warmup):
        f = budget / PAPER_EPISODES
        points = [[round(v * f) for v in p] for p in setting.warmup]
        box = validate_bounds(bounds)
        if len({tuple(p) for p in points}) == n and all(is_feasible(p, box) for p in points):
            return points
    return warmup_points(bounds, n)


def _train_scheme(config: dict, scheme: str, seed: int, run_dir: str,
                  point: list[int] | None = None, root: str | None = None) -> dict:
    """Worker entry point: one (scheme, seed) run of the final comparison (module level, so
    it pickles). With ``root`` (the study directory) the run's result files come back as
    bytes keyed by their path under it, for a driver that shares no filesystem with the
    worker (a multi-node Ray cluster)."""
    t0 = time.perf_counter()
    cfg = from_dict(config)
    curriculum, lr = scheme_curriculum(cfg, scheme, point)
    res = train(cfg, curriculum, run_dir, learning_rate=lr, scheme=scheme, seed=seed,
                progress=False)
    files = shipped_files(Path(run_dir), Path(root)) if root is not None else {}
    # busy_seconds: this call's time in the worker (wall_seconds adds earlier sessions')
    return {"run_dir": res.run_dir, "wall_seconds": res.wall_seconds, "files": files,
            "busy_seconds": time.perf_counter() - t0, "fingerprint": res.fingerprint}


def _evaluate_agent(config: dict, model_name: str, model: bytes,
                    jobs: list[tuple[str, str, int, str]]) -> dict:
    """Worker entry point: one agent's test episodes, ``jobs`` = ``(label, set name,
    episodes, policy mode)``, with ``eval.workers`` processes. The model comes as bytes
    (the worker may share no filesystem with the driver); the results go back as
    ``{label: [EpisodeResult, ...]}``, with the worker's numerics fingerprint."""
    import tempfile

    from bocurriculum import numerics

    t0 = time.perf_counter()
    cfg = from_dict(config)
    numerics.configure_torch(cfg.train.numerics)  # one thread, as evaluation workers ran
    e = cfg.eval
    out = {}
    with tempfile.TemporaryDirectory(prefix="bocurriculum-eval-") as tmp:
        path = Path(tmp) / model_name
        path.write_bytes(model)
        for label, set_name, n, mode in jobs:
            specs = episode_specs(set_name, n, "test")
            out[label] = evaluate(specs, ModelPolicy(path=str(path), mode=mode),
                                  cfg.env.kwargs(), workers=e.workers,
                                  batch_size=e.batch_size)
    return {"results": out, "busy_seconds": time.perf_counter() - t0,
            "fingerprint": numerics.fingerprint("cpu")}  # the tests run on the CPU


def _count_rows(path: Path) -> int:
    try:
        with path.open() as f:
            return max(sum(1 for _ in f) - 1, 0)
    except FileNotFoundError:
        return 0


class Study:
    """A study directory and the steps that fill it."""

    def __init__(self, cfg: StudyConfig, out: str | Path, progress: bool = True):
        self.cfg = cfg
        self.dir = Path(out)
        self.progress = progress
        self.sets = SETTING_SETS[cfg.setting]
        #: slots the steps of this thread may use (fewer while the baselines train beside)
        self.width = cfg.search.parallel
        self._lock = threading.Lock()  # study.json: the baselines may write it from a thread
        self._fingerprint: dict = {}  # the workers' numerics, once checked (check_numerics)

    # ------------------------------------------------------------------ bookkeeping
    def _meta(self) -> dict:
        path = self.dir / "study.json"
        return json.loads(path.read_text()) if path.exists() else {}

    def validate(self) -> None:
        """Checks that need the setting and the budget together, before any work starts."""
        from bocurriculum.search.space import validate_bounds

        if any(n.startswith("syllabus") for n in self.cfg.study.schemes):
            from bocurriculum.training.syllabus import require_syllabus

            require_syllabus()  # the optional extra: fail now, with the install command
        setting = get_setting(self.cfg.setting)
        budget = self.cfg.train.episodes
        bounds = setting.space_bounds(self.cfg.search.space, budget)
        try:
            validate_bounds(bounds)
            setting.manual_curriculum(budget)
            warmup_design(setting, budget, self.cfg.search.n_warmup, self.cfg.search.space)
        except ValueError as err:
            raise ConfigError(
                f"train.episodes = {budget} is too small for setting '{setting.name}' "
                f"(its BO bounds scale to {bounds}): {err}; use more episodes or fewer "
                "search.n_warmup"
            ) from err

    def open(self, validate: bool = True) -> None:
        """Create or reopen the study directory (``validate``: run :meth:`validate` first;
        the CLI has already)."""
        if validate:
            self.validate()
        self.dir.mkdir(parents=True, exist_ok=True)
        meta = self._meta()
        config = result_identity(self.cfg)
        if meta and strip_not_results(meta["config"]) != config:
            diff = sorted(k for k in config if meta["config"].get(k) != config[k])
            raise ResumeError(
                f"{self.dir} holds a study with another configuration (differs in {diff}); "
                "use another --out directory, or the same preset and --config as before"
            )
        if not meta:
            meta = {"config": config, "setting": self.cfg.setting, "timings": {}}
        said = {"reference": self.cfg.study.compared_with,  # the report's reference
                "schemes": list(self.cfg.study.schemes),  # for `bocurriculum status`
                "parallel": self.cfg.search.parallel}
        if any(meta.get(k) != v for k, v in said.items()):
            meta.update(said)
            write_json_atomic(self.dir / "study.json", meta)

    def check_numerics(self, ex=None) -> dict:
        """Every place work runs (each Ray node, or one local worker) reports its numerics
        fingerprint before anything trains: they must agree with each other and with the one
        this study was started under (``study.json``), else a one-line ResumeError (unless
        mixing is allowed: ``--allow-mixed-fingerprints``). Returns the fingerprint. The
        study's first executor does it (:meth:`_executor`, on that executor: no second Ray
        is started for it); ``ex=None`` probes on an executor of its own."""
        from bocurriculum import numerics

        t = self.cfg.train
        if ex is None:
            with self._executor():  # the first executor checks (below)
                return self._fingerprint
        prints = ex.probe_all(numerics.probe, t.numerics, t.torch_threads, t.device)
        return self._check_fingerprints(prints)

    def _check_fingerprints(self, prints: list[dict], what: str = "work on another node of "
                            "the Ray cluster") -> dict:
        """``prints`` must agree with each other and with ``study.json``'s (stored there when
        it has none); a one-line ResumeError otherwise (unless mixing is allowed)."""
        from bocurriculum import numerics

        prints = [p for p in prints if p]  # results from before fingerprints carry none
        if not prints:
            return self._fingerprint
        fp = prints[0]
        for other in prints[1:]:
            diffs = numerics.differences(fp, other)
            if diffs and not numerics.mixing_allowed():
                raise numerics.mixed_error(what, diffs)
        if not self._fingerprint:  # said once, not again with every result
            for line in numerics.warnings_for(fp):
                self.say(f"warning: {line}")
        with self._lock:
            meta = self._meta()
            stored = meta.get("fingerprint")
            if stored is not None:
                diffs = numerics.differences(stored, fp)
                if diffs and not numerics.mixing_allowed():
                    raise numerics.mixed_error(f"the study in {self.dir}", diffs)
            else:
                meta["fingerprint"] = fp
                write_json_atomic(self.dir / "study.json", meta)
        self._fingerprint = fp
        return fp

    def _check_test_fingerprint(self, fp: dict | None, prints: dict, what: str) -> None:
        """An agent's test must share the fingerprint of the tests before it and, when the
        study trains on the CPU (as tests always run), the study's."""
        from bocurriculum import numerics

        if not fp:
            return
        if self.cfg.train.device == "cpu":
            self._check_fingerprints([fp], what)
        earlier = next((p for by_seed in prints.values() for p in by_seed.values() if p), None)
        diffs = numerics.differences(earlier, fp) if earlier else []
        if diffs and not numerics.mixing_allowed():
            raise numerics.mixed_error(what, diffs)

    def _timing(self, step: str, seconds: float, busy: float | None = None,
                beside: str | None = None, slots: float | None = None) -> None:
        """Add ``seconds`` of wall-clock time to ``step``, and ``busy`` seconds its training
        runs were in flight out of ``self.width`` (the step's slots) x ``seconds``
        slot-seconds, so that the report can say how full the training slots were. ``busy`` is the workers' own time for the final-comparison runs and the
        journal's submit-to-result time (start-up included) for search runs; a failed
        attempt's time and a step that fails are not counted. ``beside``: the step this one
        ran beside (its time overlaps that one's and is not added to the total); ``slots``:
        its slot-seconds, where not ``self.width`` x ``seconds``."""
        with self._lock:
            meta = self._meta()
            meta["timings"][step] = round(seconds + meta["timings"].get(step, 0.0), 1)
            if busy is not None:
                kept = meta.setdefault("busy", {})
                used, kept_slots = kept.get(step, (0.0, 0.0))
                had = self.width * seconds if slots is None else slots
                kept[step] = [round(used + busy, 1), round(kept_slots + had, 1)]
            if beside is not None:
                meta.setdefault("beside", {})[step] = beside
            write_json_atomic(self.dir / "study.json", meta)

    def _check_journal(self, journal) -> None:
        """The search runs' fingerprints (their journal metrics) against the study's: where
        the executor does not probe before work (Ray), this is where a node that computes
        other numbers is found."""
        prints = [r.metrics.get("fingerprint") or {} for r in journal.runs()
                  if r.status == "done"]
        self._check_fingerprints(prints, "a search run in the journal")

    @staticmethod
    def _journal_busy(journal, since: float, until: float = math.inf) -> float:
        """Seconds of the journal's runs whose latest attempt started in ``[since, until)``
        (epoch seconds) and ended."""
        return float(sum(r.duration for r in journal.runs()
                         if r.duration is not None and r.started is not None
                         and since <= r.started < until))

    def say(self, text: str) -> None:
        if self.progress:
            print(text, flush=True)

    def _executor(self, parallel: int | None = None):
        from bocurriculum import numerics
        from bocurriculum.executors import make_executor

        s = self.cfg.search
        numerics.apply(self.cfg.train.numerics)  # before the executor starts: workers inherit
        ex = make_executor(s.executor, parallel or self.width, s.ray_address or None,
                           env_vars=numerics.environment(self.cfg.train.numerics))
        if not self._fingerprint and ex.probe_before_work:  # compare before any training
            try:
                self.check_numerics(ex)
            except BaseException:
                ex.shutdown()
                raise
        return ex

    # ------------------------------------------------------------------ steps
    def run_dir(self, scheme: str, seed: int) -> Path:
        """The final-comparison training run of one scheme and seed."""
        return self.dir / "runs" / scheme / f"seed_{seed:02d}"

    def _untrained(self, schemes) -> list[tuple[str, int]]:
        """The (scheme, final seed) runs of ``schemes`` not finished yet."""
        return [(sc, sd) for sc in schemes for sd in self.cfg.seed_plan().final
                if not (self.run_dir(sc, sd) / "summary.json").exists()]

    def _submit_run(self, ex, key, scheme: str, seed: int, point: list[int] | None) -> None:
        """One final-comparison run as a unit on ``ex``; its outcome goes to
        :meth:`_take_run`."""
        ex.submit(key, _train_scheme, self.cfg.to_dict(), scheme, seed,
                  str(self.run_dir(scheme, seed)), point, str(self.dir))

    def _take_run(self, outcome) -> float:
        """Write a finished run's result files (they come back as bytes, so the runs need no
        filesystem shared with the workers; identical ones are skipped); its busy seconds."""
        from bocurriculum.search.loop import write_files

        if not outcome.ok:
            raise RuntimeError(f"training {outcome.key} failed:\n{outcome.value}")
        self._check_fingerprints([outcome.value.get("fingerprint") or {}],
                                 f"the final-comparison run {outcome.key}")
        write_files(self.dir, outcome.value.get("files") or {})
        return float(outcome.value.get("busy_seconds") or 0.0)

    def _episodes_done(self, runs) -> int:
        """Training episodes the final-comparison ``runs`` have logged (progress bars)."""
        eps = self.cfg.train.episodes
        return sum(min(_count_rows(self.run_dir(sc, sd) / "episodes.csv"), eps)
                   for sc, sd in runs)

    def _train_final(self, schemes: tuple[str, ...], step: str,
                     parallel: int | None = None, stop: threading.Event | None = None,
                     beside: str | None = None) -> tuple[float, float] | None:
        """Train the unsearched ``schemes`` x the final seeds, as one batch of parallel units
        on the executor, so that no slot idles while a run of any of them waits.
        ``parallel``: slots (default ``self.width``); ``stop``: return early when set;
        ``beside``: the step these runs train beside, which then records no timing and
        returns ``(seconds, busy seconds)`` for the caller to record."""
        todo = self._untrained(schemes)
        if not todo:
            self.say(f"{step}: done before, reused")
            return None
        from tqdm.auto import tqdm

        t0 = time.perf_counter()
        busy = 0.0
        eps = self.cfg.train.episodes
        where = f", beside the {beside}" if beside else ""
        bar = tqdm(total=eps * len(todo), desc=f"{step} ({', '.join(schemes)} x "
                   f"{len(self.cfg.seed_plan().final)} seeds{where})", unit="ep",
                   disable=not self.progress, dynamic_ncols=True, position=1 if beside else None)
        with self._executor(parallel) as ex:
            for scheme, seed in todo:
                self._submit_run(ex, (scheme, seed), scheme, seed, None)
            left = set(todo)
            while left:
                if stop is not None and stop.is_set():  # the steps beside it failed
                    bar.close()
                    return None
                for outcome in ex.wait(timeout=2.0):
                    left.discard(outcome.key)
                    try:
                        busy += self._take_run(outcome)
                    except RuntimeError:
                        bar.close()
                        raise
                bar.n = self._episodes_done(todo)
                bar.refresh()
        bar.close()
        if beside:
            return time.perf_counter() - t0, busy
        self._timing(step, time.perf_counter() - t0, busy)
        return None

    def _fixed_schemes(self) -> tuple[str, ...]:
        return tuple(n for n in self.cfg.study.schemes if not SCHEMES[n].searched)

    def baselines(self) -> None:
        """Train every scheme that needs no search (PPO-Default, the manual curriculum, ...)
        with every final seed."""
        fixed = self._fixed_schemes()
        if fixed:
            self._train_final(fixed, "baselines")

    @contextlib.contextmanager
    def baselines_beside_search(self):
        """Train the baselines beside the BO search run in this context, on the slots it can
        never fill (:func:`~bocurriculum.study.estimate.beside_search_width`), or before it, on
        every slot, where there are none (or the search has begun already: a resumed study).
        Beside: a thread trains them with their own executor of that many slots while the
        search gets the rest; leaving the context waits for them (and stops them when the
        search failed or was interrupted). Their time is recorded as the step
        ``BESIDE_STEP``, not added to the study's total; its slot-seconds are their slots x
        the whole context, idle ones included; waiting for them after the search, if at all,
        is a step of its own."""
        fixed = self._fixed_schemes()
        todo = self._untrained(fixed)
        begun = (self.dir / "search" / "journal.sqlite").exists()
        width = 0 if begun else beside_search_width(self.cfg, len(todo))
        if not width:
            self.baselines()
            yield
            return
        result: list = []
        stop = threading.Event()

        def train_baselines() -> None:
            try:
                result.append(self._train_final(fixed, "baselines", parallel=width, stop=stop,
                                                beside="search"))
            except BaseException as err:  # noqa: BLE001 - raised in the main thread
                result.append(err)
                self.say(f"baselines: failed ({type(err).__name__}); the search goes on, "
                         "and the study stops after it")

        parallel = self.cfg.search.parallel
        self.say(f"baselines: {len(todo)} runs beside the search, {width} at once on slots "
                 f"it cannot use (it keeps {parallel - width} of {parallel})")
        # a Ray the study owns for both (an executor that started Ray stops it at its end)
        owner = self._executor() if self.cfg.search.executor == "ray" else contextlib.nullcontext()
        t0 = time.perf_counter()
        with owner:
            thread = threading.Thread(target=train_baselines, name="baselines", daemon=True)
            self.width = parallel - width
            thread.start()
            try:
                try:
                    yield
                except BaseException:
                    stop.set()
                    raise
                finally:
                    t_search = time.perf_counter()
                    try:
                        thread.join()
                    except BaseException:  # e.g. Ctrl-C while waiting: stop them, then go
                        stop.set()
                        thread.join()
                        raise
            finally:
                self.width = parallel
        if result and isinstance(result[0], BaseException):
            raise result[0]
        if result and result[0] is not None:
            seconds, busy = result[0]
            self._timing(BESIDE_STEP, seconds, busy, beside="search",
                         slots=width * (time.perf_counter() - t0))
        wait = time.perf_counter() - t_search
        if wait > 1.0:
            self._timing("waiting for the baselines", wait)

    def random_search(self) -> dict | None:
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
        sdir = self.dir / "search"
        path = sdir / "random_best.json"
        if path.exists():
            self.say("random search: done before, reused")
            return json.loads(path.read_text())
        setting = get_setting(cfg.setting)
        bounds = setting.space_bounds(s.space, cfg.train.episodes)
        warm = warmup_design(setting, cfg.train.episodes, s.n_warmup, s.space)
        plan = cfg.seed_plan()
        objective = CurriculumTrial(cfg.to_dict(), str(sdir))

        def draw(n: int) -> list[list[int]]:
            return random_points(bounds, n, cfg.train.seed, exclude=warm)

        t0, since = time.perf_counter(), time.time()
        common = {"parallel": self.width, "max_retries": s.max_retries,
                  "progress": self.progress, "status": self._trial_status(objective),
                  "files_root": sdir}
        with Journal(sdir / "journal.sqlite") as journal, self._executor() as ex:
            trials = run_random_search(objective, journal, ex, draw, s.n_trials,
                                       plan.search, **common)
            pool = journal.completed("warmup") + [t for t in trials if t.status == "done"]
            ranked = rank_by_observed(pool)
            if not ranked:
                raise RuntimeError("random search finished without a successful trial")
            chosen, confirmed = ranked[0], []
            if s.confirm_top:
                top = [list(t.point) for t in ranked[: s.confirm_top]]
                bo_confirmed = {tuple(t.point): t for t in journal.trials(phase="confirm")
                                if list(t.seeds) == list(plan.confirm)}
                new = [p for p in top if tuple(p) not in bo_confirmed]
                mine = run_confirmation(objective, journal, ex, new, plan.confirm,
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
        best = {"trial": chosen.id, "point": list(chosen.point), "objective": chosen.objective,
                "stderr": chosen.stderr, "phase": chosen.phase,
                "ranked": [{"trial": t.id, "point": list(t.point), "mean": t.objective,
                            "stderr": t.stderr} for t in ranked],
                "confirmed": [{"trial": t.id, "point": list(t.point), "mean": t.objective,
                               "stderr": t.stderr, "values": list(t.values),
                               "status": t.status, "phase": t.phase} for t in confirmed],
                "rule": (f"best confirmed mean among the top {s.confirm_top} by observed mean"
                         if s.confirm_top else "highest observed mean")}
        write_json_atomic(path, best)
        return best

    def search(self):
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
        setting = get_setting(cfg.setting)
        sdir = self.dir / "search"
        sdir.mkdir(parents=True, exist_ok=True)
        best_path = sdir / "best.json"
        if best_path.exists():
            self.say("search: done before, reused")
            return json.loads(best_path.read_text())
        bounds = setting.space_bounds(s.space, cfg.train.episodes)
        optimizer = self._optimizer(setting, bounds)
        warm = warmup_design(setting, cfg.train.episodes, s.n_warmup, s.space)
        plan = cfg.seed_plan()
        t0, since = time.perf_counter(), time.time()
        objective = CurriculumTrial(cfg.to_dict(), str(sdir))
        d = cfg.to_dict()
        with Journal(sdir / "journal.sqlite") as journal, self._executor() as ex:
            result = run_search(
                objective, optimizer, journal, ex, warm, s.n_trials, seeds=plan.search,
                first_seeds=plan.first, batch=s.batch, parallel=self.width,
                max_retries=s.max_retries, progress=self.progress,
                config={"train": d["train"], "ppo": d["ppo"], "env": d["env"],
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
            if s.confirm_top:
                top = [list(t.point) for t, _ in distinct_top(
                    result.ranked, s.confirm_top, s.confirm_spacing, result.length_scales)]
                trials = run_confirmation(
                    objective, journal, ex, top, plan.confirm, parallel=self.width,
                    max_retries=s.max_retries, progress=self.progress,
                    status=self._trial_status(objective), files_root=sdir)
                confirmed = [{"trial": t.id, "point": list(t.point), "mean": t.objective,
                              "stderr": t.stderr, "values": list(t.values),
                              "status": t.status} for t in trials]
                pick = select_confirmed(trials)
                if pick is None:
                    raise RuntimeError("every confirmation trial failed; see the journal")
                chosen = pick
                self._timing("confirmation", time.perf_counter() - t0,
                             self._journal_busy(journal, until))
            done = [t for t in journal.completed() if t.phase in ("warmup", "bo")]
            self._check_journal(journal)
        self._save_posterior(bounds, setting, done, sdir)
        best = {"trial": chosen.id, "point": list(chosen.point), "objective": chosen.objective,
                "stderr": chosen.stderr, "phase": chosen.phase,
                "recommended": ranked[0], "ranked": ranked, "confirmed": confirmed,
                "diagnostics": result.diagnostics,
                "warmup": [list(p) for p in warm],
                "space": s.space,
                "schedule": [list(r) for r in setting.space_curriculum(
                    s.space, list(chosen.point), cfg.train.episodes).table()],
                "rule": ("best confirmed mean among the top "
                         f"{s.confirm_top} distinct (spacing {s.confirm_spacing:g} length "
                         "scales) by GP posterior mean" if s.confirm_top else
                         "highest GP posterior mean among the told points")}
        write_json_atomic(best_path, best)
        return best

    def _trial_status(self, objective: CurriculumTrial):
        """Episodes done by each running run, for the search's progress bar."""
        budget = self.cfg.train.episodes

        def status(keys: list[tuple[int, int]]) -> str:
            return ", ".join(
                f"#{i}/s{sd} {_count_rows(objective.run_dir(i, sd) / 'episodes.csv')}/{budget}"
                for i, sd in keys)

        return status

    def _optimizer(self, setting, bounds):
        """The BO optimiser of this study's configuration (fresh, no observations)."""
        from bocurriculum.search.optimizer import CurriculumBO

        s = self.cfg.search
        lam = setting.ucb_lambda if s.ucb_lambda is None else s.ucb_lambda
        return CurriculumBO(
            bounds, setting.space_length_scales(s.space, self.cfg.train.episodes),
            ucb_lambda=lam, seed=self.cfg.train.seed,
            fit_length_scales=s.fit_length_scales, prior_mean=s.prior_mean,
            seed_model=s.seed_model,
        )

    def _save_posterior(self, bounds, setting, done, sdir: Path, n: int = 40) -> None:
        """GP posterior over each pair of changepoints (the others at the best point)."""
        from bocurriculum.search.loop import fit_optimizer
        from bocurriculum.search.optimizer import posterior_grid

        opt = fit_optimizer(self._optimizer(setting, bounds), done)
        X = np.array([t.point for t in done], dtype=float)
        y = np.array([t.objective for t in done], dtype=float)
        arrays = {"X": X, "y": y, "bounds": np.array(bounds, dtype=float),
                  "noise_var": opt.noise_var}
        d = len(bounds)
        for i in range(d):
            for j in range(i + 1, d):
                g = posterior_grid(opt, (i, j), n=n)  # others fixed at the recommended point
                arrays[f"mean_{i}{j}"] = g.mean
                arrays[f"std_{i}{j}"] = g.std
                arrays[f"grid_{i}{j}_i"] = g.axis_i
                arrays[f"grid_{i}{j}_j"] = g.axis_j
        np.savez(sdir / "posterior.npz", **arrays)

    def _model(self, scheme: str, seed: int) -> str:
        run_dir = self.run_dir(scheme, seed)
        TrainResult.load(run_dir)  # the run finished (raises if its summary is missing)
        return str(run_dir / model_file(self.cfg))

    def evaluation_jobs(self) -> list[tuple[str, int, str, str, int]]:
        """``(scheme, seed, set name, file label, episodes)`` of the final evaluation."""
        e, sets = self.cfg.eval, self.sets
        jobs = []
        for scheme in self.cfg.study.schemes:
            for seed in self.cfg.seed_plan().final:
                jobs.append((scheme, seed, sets.hard, "hard", e.test_episodes))
                jobs.append((scheme, seed, sets.easy, "easy", e.test_episodes))
                if e.compare_stochastic:
                    jobs.append((scheme, seed, sets.hard, "hard_stochastic", e.test_episodes))
                for i, b in enumerate(sets.buckets):
                    jobs.append((scheme, seed, b, f"bucket{i + 1}", e.bucket_episodes))
        return jobs

    def _chosen_points(self) -> dict[str, list[int]]:
        """The curricula the searches chose: ``{"bo": point, "random": point}`` (the searched
        schemes of the study)."""
        chosen = {}
        for scheme, name in (("bo", "best.json"), ("random", "random_best.json")):
            if scheme in self.cfg.study.schemes:
                best = json.loads((self.dir / "search" / name).read_text())
                chosen[scheme] = list(best["point"])
        return chosen

    def final(self) -> dict:
        """Train the curricula the searches chose (BO, random search) with every final seed,
        and test every (scheme, seed) agent on the same test episodes, as one batch of units
        on the executor: an agent's test starts as soon as its training is done and a slot
        is free, so no slot idles while any of this work waits (e.g. during an odd last
        training run). Per-episode CSVs and ``eval/summary.json`` (``{scheme: {seed: {label:
        summary}}}``) are written after each agent. The step is "bo runs and evaluation"
        (or "bo and random runs and evaluation"; "evaluation" without a searched scheme)."""
        from tqdm.auto import tqdm

        chosen = self._chosen_points()
        step = f"{' and '.join(chosen)} runs and evaluation" if chosen else "evaluation"
        train_todo = self._untrained(chosen)
        edir = self.dir / "eval"
        edir.mkdir(exist_ok=True)
        summary_path = edir / "summary.json"
        summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
        prints_path = edir / "fingerprints.json"  # {scheme: {seed: the tester's fingerprint}}
        prints = json.loads(prints_path.read_text()) if prints_path.exists() else {}
        e = self.cfg.eval
        todo: dict[tuple[str, int], list[tuple[str, str, int, str]]] = {}
        for scheme, seed, set_name, label, n in self.evaluation_jobs():
            if label not in summary.get(scheme, {}).get(str(seed), {}):
                mode = "stochastic" if label == "hard_stochastic" else e.policy_mode
                todo.setdefault((scheme, seed), []).append((label, set_name, n, mode))
        if not train_todo and not todo:
            self.say(f"{step}: done before, reused")
            return summary
        eps = self.cfg.train.episodes
        bar = tqdm(total=eps * len(train_todo) + sum(j[2] for v in todo.values() for j in v),
                   desc=f"{step} ({len(train_todo)} runs, {len(todo)} agents)", unit="ep",
                   disable=not self.progress, dynamic_ncols=True)
        t0 = time.perf_counter()
        busy = 0.0
        config = self.cfg.to_dict()
        tested = 0

        def submit_test(ex, agent: tuple[str, int]) -> None:
            model = Path(self._model(*agent))
            ex.submit(("test", *agent), _evaluate_agent, config, model.name, model.read_bytes(),
                      todo[agent])

        with self._executor() as ex:
            # FIFO: the trainings first, then the tests of the agents trained already
            for scheme, seed in train_todo:
                self._submit_run(ex, ("train", scheme, seed), scheme, seed, chosen[scheme])
            for agent in todo:
                if agent not in train_todo:
                    submit_test(ex, agent)
            left = {("train", *a) for a in train_todo} | {("test", *a) for a in todo}
            while left:
                for outcome in ex.wait(timeout=2.0):
                    left.discard(outcome.key)
                    kind, agent = outcome.key[0], outcome.key[1:]
                    if not outcome.ok:
                        bar.close()
                        what = "training" if kind == "train" else "testing"
                        raise RuntimeError(f"{what} {agent} failed:\n{outcome.value}")
                    if kind == "train":
                        busy += self._take_run(outcome)
                        if agent in todo:
                            submit_test(ex, agent)
                        continue
                    busy += float(outcome.value.get("busy_seconds") or 0.0)
                    scheme, seed = agent
                    fp = outcome.value.get("fingerprint")
                    self._check_test_fingerprint(fp, prints, f"the test of {scheme} seed {seed}")
                    out = edir / scheme / f"seed_{seed:02d}"
                    out.mkdir(parents=True, exist_ok=True)
                    for label, set_name, _n, mode in todo[agent]:
                        results = outcome.value["results"][label]
                        write_csv(results, out / f"{label}.csv")
                        summary.setdefault(scheme, {}).setdefault(str(seed), {})[label] = {
                            "set": set_name, "mode": mode, **summarize(results)}
                    # after each agent: a kill loses the agents in flight at most
                    prints.setdefault(scheme, {})[str(seed)] = fp
                    write_json_atomic(prints_path, prints)
                    write_json_atomic(summary_path, summary)
                    tested += sum(j[2] for j in todo[agent])
                bar.n = tested + self._episodes_done(train_todo)
                bar.refresh()
        bar.close()
        self._timing(step, time.perf_counter() - t0, busy)
        return summary

    def video(self, max_frames: int = 250) -> Path | None:
        """A GIF of the BO agent on a hard test track (every other frame)."""
        path = self.dir / "eval" / "bo_hard.gif"
        if path.exists() or not self.cfg.eval.video or "bo" not in self.cfg.study.schemes:
            return path if path.exists() else None
        import gymnasium as gym
        import imageio.v3 as iio

        from bocurriculum.envs import ENV_ID

        spec = episode_specs(self.sets.buckets[-1], 1, "test")[0]  # the hardest level
        env = gym.make(ENV_ID, **self.cfg.env.kwargs(), render_mode="rgb_array")
        obs, _ = env.reset(seed=spec.seed, options={"turn_rate": spec.turn_rate,
                                                    "obstacle_prob": spec.obstacle_prob})
        seed0 = self.cfg.seed_plan().final[0]
        act = ModelPolicy(path=self._model("bo", seed0), mode=self.cfg.eval.policy_mode)([env],
                                                                                   [spec.seed])
        frames = []
        for t in range(max_frames * 2):
            obs, _, term, trunc, _ = env.step(act(obs[None], np.ones(1, bool))[0])
            if t % 2 == 0:
                frames.append(env.render())
            if term or trunc:
                break
        env.close()
        with atomic_path(path) as tmp:  # a kill mid-write leaves no half GIF looking finished
            iio.imwrite(tmp, np.stack(frames), duration=40, loop=0)
        return path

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
    try:
        study.video()
    except ImportError as err:  # the fast renderer is needed for frames
        study.say(f"video skipped: {err}")
    paths = study.report()
    return Path(paths.get("report.md", study.dir / "report.md"))
