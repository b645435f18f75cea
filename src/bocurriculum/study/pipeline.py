"""The paper's whole study, resumable step by step.

``run_study`` trains PPO-Default and the manual curriculum (at once, on the executor), runs
the BO curriculum search, evaluates the three agents on the same test episodes, and writes the
report. Each step leaves its results in the study directory and is skipped when they are
there, so rerunning the same command continues where it stopped::

    STUDY/study.json       the configuration (a different one is refused) and step timings
    STUDY/default/         PPO-Default training run
    STUDY/manual/          manual-curriculum training run
    STUDY/search/          journal.sqlite, trials/, best.json, posterior.npz
    STUDY/eval/            {scheme}_{set}.csv per-episode results, summary.json, bo_hard.gif
    STUDY/report.md, report.html, figures/
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from bocurriculum.config import StudyConfig, from_dict
from bocurriculum.curriculum import DEFAULT_PARAMS, PAPER_EPISODES, Curriculum, get_setting
from bocurriculum.errors import ConfigError, ResumeError
from bocurriculum.evaluation import SETTING_SETS, episode_specs, evaluate, summarize, write_csv
from bocurriculum.study.trial import CurriculumTrial, Reevaluation, curriculum_lr
from bocurriculum.training import ModelPolicy, TrainResult, train
from bocurriculum.training.run import result_identity, strip_not_results
from bocurriculum.utils import write_json_atomic

SCHEMES = ("default", "manual", "bo")



def warmup_design(setting, budget: int, n: int) -> list[list[int]]:
    """The warm-up points: the authors' five (scaled to the budget) where the setting has them
    and ``n == 5`` (they include the manual curriculum), else ``n`` points evenly spaced along
    the diagonal of the bounds."""
    from bocurriculum.search.space import is_feasible, validate_bounds, warmup_points

    bounds = setting.scaled_bounds(budget)
    if setting.warmup and n == len(setting.warmup):
        f = budget / PAPER_EPISODES
        points = [[round(v * f) for v in p] for p in setting.warmup]
        box = validate_bounds(bounds)
        if len({tuple(p) for p in points}) == n and all(is_feasible(p, box) for p in points):
            return points
    return warmup_points(bounds, n)


def default_curriculum(cfg: StudyConfig) -> Curriculum:
    """PPO-Default trains on the default environment: kappa 0.31, p 0.05 (kappa 0.31 and p 0
    in the turn-rate setting, whose environments have no obstacles)."""
    params = dict(DEFAULT_PARAMS)
    if cfg.setting == "turn_rate":
        params["obstacle_prob"] = 0.0
    return Curriculum.constant(params, cfg.train.episodes)


def _train_baseline(config: dict, scheme: str, run_dir: str) -> dict:
    """Worker entry point: train one baseline (module level, so it pickles)."""
    cfg = from_dict(config)
    if scheme == "default":
        res = train(cfg, default_curriculum(cfg), run_dir, scheme="default", progress=False)
    else:
        cur = get_setting(cfg.setting).manual_curriculum(cfg.train.episodes)
        res = train(cfg, cur, run_dir, learning_rate=curriculum_lr(cfg), scheme="manual",
                    progress=False)
    return {"run_dir": res.run_dir, "wall_seconds": res.wall_seconds}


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

    # ------------------------------------------------------------------ bookkeeping
    def _meta(self) -> dict:
        path = self.dir / "study.json"
        return json.loads(path.read_text()) if path.exists() else {}

    def validate(self) -> None:
        """Checks that need the setting and the budget together, before any work starts."""
        from bocurriculum.search.space import validate_bounds

        setting = get_setting(self.cfg.setting)
        budget = self.cfg.train.episodes
        bounds = setting.scaled_bounds(budget)
        try:
            validate_bounds(bounds)
            setting.manual_curriculum(budget)
            warmup_design(setting, budget, self.cfg.search.n_warmup)
        except ValueError as err:
            raise ConfigError(
                f"train.episodes = {budget} is too small for setting '{setting.name}' "
                f"(its BO bounds scale to {bounds}): {err}; use more episodes or fewer "
                "search.n_warmup"
            ) from err

    def open(self) -> None:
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
            write_json_atomic(self.dir / "study.json",
                        {"config": config, "setting": self.cfg.setting, "timings": {}})

    def _timing(self, step: str, seconds: float) -> None:
        meta = self._meta()
        meta["timings"][step] = round(seconds + meta["timings"].get(step, 0.0), 1)
        write_json_atomic(self.dir / "study.json", meta)

    def say(self, text: str) -> None:
        if self.progress:
            print(text, flush=True)

    def _executor(self):
        from bocurriculum.executors import make_executor

        s = self.cfg.search
        return make_executor(s.executor, s.parallel, s.ray_address or None)

    # ------------------------------------------------------------------ steps
    def baselines(self) -> None:
        """Train PPO-Default and the manual curriculum (concurrently when parallel > 1)."""
        todo = [s for s in ("default", "manual") if not (self.dir / s / "summary.json").exists()]
        if not todo:
            self.say("baselines: done before, reused")
            return
        from tqdm.auto import tqdm

        t0 = time.perf_counter()
        total = self.cfg.train.episodes * len(todo)
        bar = tqdm(total=total, desc=f"baselines ({', '.join(todo)})", unit="ep",
                   disable=not self.progress, dynamic_ncols=True)
        with self._executor() as ex:
            for scheme in todo:
                ex.submit(scheme, _train_baseline, self.cfg.to_dict(), scheme,
                          str(self.dir / scheme))
            left = set(todo)
            while left:
                for outcome in ex.wait(timeout=2.0):
                    left.discard(outcome.key)
                    if not outcome.ok:
                        bar.close()
                        raise RuntimeError(f"training {outcome.key} failed:\n{outcome.value}")
                done = sum(min(_count_rows(self.dir / s / "episodes.csv"), self.cfg.train.episodes)
                           for s in todo)
                bar.n = done
                bar.refresh()
        bar.close()
        self._timing("baselines", time.perf_counter() - t0)

    def search(self):
        """The BO curriculum search; writes ``search/best.json`` and ``posterior.npz``."""
        from bocurriculum.search.journal import Journal
        from bocurriculum.search.loop import run_search

        cfg, s = self.cfg, self.cfg.search
        setting = get_setting(cfg.setting)
        sdir = self.dir / "search"
        sdir.mkdir(parents=True, exist_ok=True)
        best_path = sdir / "best.json"
        if best_path.exists():
            self.say("search: done before, reused")
            return json.loads(best_path.read_text())
        bounds = setting.scaled_bounds(cfg.train.episodes)
        optimizer = self._optimizer(setting, bounds)
        warm = warmup_design(setting, cfg.train.episodes, s.n_warmup)
        t0 = time.perf_counter()
        objective = CurriculumTrial(cfg.to_dict(), str(sdir))
        reeval = (Reevaluation(cfg.to_dict(), s.reeval_episodes, str(sdir))
                  if s.reeval_top_k else None)
        with Journal(sdir / "journal.sqlite") as journal, self._executor() as ex:
            result = run_search(
                objective, optimizer, journal, ex, warm, s.n_trials, parallel=s.parallel,
                max_retries=s.max_retries, progress=self.progress,
                config={"train": cfg.to_dict()["train"], "ppo": cfg.to_dict()["ppo"],
                        "env": cfg.to_dict()["env"], "objective": s.objective,
                        "objective_k": s.objective_k, "seeds": s.seeds},
                reevaluate=reeval, top_k=max(s.reeval_top_k, 1),
                status=self._trial_status(objective), files_root=sdir,
            )
            done = journal.completed()
        if result.best is None:
            raise RuntimeError("the search finished without a single successful trial")
        self._save_posterior(bounds, setting, done, sdir)
        best = {"trial": result.best.id, "point": list(result.best.point),
                "objective": result.best.objective,
                "run_dir": str(sdir / result.best.artefacts["run_dir"]),
                "reevaluated": {str(k): v for k, v in result.reevaluated.items()}}
        write_json_atomic(best_path, best)
        self._timing("search", time.perf_counter() - t0)
        return best

    def _trial_status(self, objective: CurriculumTrial):
        """Episodes done by each running trial, for the search's progress bar."""
        s = self.cfg.search
        budget = self.cfg.train.episodes * (s.seeds if s.objective == "mean_seeds" else 1)

        def status(ids: list[int]) -> str:
            parts = []
            for i in ids:
                done = sum(_count_rows(p) for p in objective.trial_dir(i).glob("**/episodes.csv"))
                parts.append(f"#{i} {done}/{budget} ep")
            return ", ".join(parts)

        return status

    def _optimizer(self, setting, bounds):
        """The BO optimiser of this study's configuration (fresh, no observations)."""
        from bocurriculum.search.optimizer import CurriculumBO

        s = self.cfg.search
        return CurriculumBO(
            bounds, setting.scaled_length_scales(self.cfg.train.episodes),
            ucb_lambda=s.ucb_lambda or setting.ucb_lambda, seed=self.cfg.train.seed,
            fit_length_scales=s.fit_length_scales,
        )

    def _save_posterior(self, bounds, setting, done, sdir: Path, n: int = 40) -> None:
        """GP posterior over each pair of changepoints (the others at the best point)."""
        from bocurriculum.search.optimizer import posterior_grid

        opt = self._optimizer(setting, bounds)
        X = np.array([t.point for t in done], dtype=float)
        y = np.array([t.objective for t in done], dtype=float)
        opt.tell(X.tolist(), y.tolist())
        arrays = {"X": X, "y": y, "bounds": np.array(bounds, dtype=float)}
        d = len(bounds)
        for i in range(d):
            for j in range(i + 1, d):
                g = posterior_grid(opt, (i, j), n=n)  # others fixed at the best observed point
                arrays[f"mean_{i}{j}"] = g.mean
                arrays[f"std_{i}{j}"] = g.std
                arrays[f"grid_{i}{j}_i"] = g.axis_i
                arrays[f"grid_{i}{j}_j"] = g.axis_j
        np.savez(sdir / "posterior.npz", **arrays)

    def _model(self, scheme: str) -> str:
        run_dir = (self.dir / scheme) if scheme != "bo" else Path(
            json.loads((self.dir / "search" / "best.json").read_text())["run_dir"])
        TrainResult.load(run_dir)  # the run finished (raises if its summary is missing)
        return str(run_dir / "model_best.zip")

    def evaluation_jobs(self) -> list[tuple[str, str, str, int]]:
        """``(scheme, set name, file label, episodes)`` of the final evaluation."""
        e, sets = self.cfg.eval, self.sets
        jobs = []
        for scheme in SCHEMES:
            jobs.append((scheme, sets.easy, "easy", e.test_episodes))
            jobs.append((scheme, sets.hard, "hard", e.test_episodes))
            if e.compare_stochastic:
                jobs.append((scheme, sets.hard, "hard_stochastic", e.test_episodes))
            for i, b in enumerate(sets.buckets):
                jobs.append((scheme, b, f"bucket{i + 1}", e.bucket_episodes))
        return jobs

    def evaluate(self) -> dict:
        """Every scheme on the same test episodes; per-episode CSVs and ``summary.json``."""
        from tqdm.auto import tqdm

        edir = self.dir / "eval"
        edir.mkdir(exist_ok=True)
        summary_path = edir / "summary.json"
        summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
        jobs = [j for j in self.evaluation_jobs() if j[2] not in summary.get(j[0], {})]
        if not jobs:
            self.say("evaluation: done before, reused")
            return summary
        t0 = time.perf_counter()
        bar = tqdm(total=sum(j[3] for j in jobs), desc="evaluate", unit="ep",
                   disable=not self.progress, dynamic_ncols=True)
        e = self.cfg.eval
        for scheme, set_name, label, n in jobs:
            bar.set_postfix_str(f"{scheme} {label}")
            mode = "stochastic" if label == "hard_stochastic" else e.policy_mode
            specs = episode_specs(set_name, n, "test")
            results = evaluate(specs, ModelPolicy(path=self._model(scheme), mode=mode),
                               self.cfg.env.kwargs(), workers=e.workers, batch_size=e.batch_size,
                               progress=bar.update)
            write_csv(results, edir / f"{scheme}_{label}.csv")
            summary.setdefault(scheme, {})[label] = {"set": set_name, "mode": mode,
                                                     **summarize(results)}
            write_json_atomic(summary_path, summary)  # after each job: a kill loses one job at most
        bar.close()
        self._timing("evaluation", time.perf_counter() - t0)
        return summary

    def video(self, max_frames: int = 250) -> Path | None:
        """A GIF of the BO agent on a hard test track (every other frame)."""
        path = self.dir / "eval" / "bo_hard.gif"
        if path.exists() or not self.cfg.eval.video:
            return path if path.exists() else None
        import gymnasium as gym
        import imageio.v3 as iio

        from bocurriculum.envs import ENV_ID

        spec = episode_specs(self.sets.buckets[-1], 1, "test")[0]  # the hardest level
        env = gym.make(ENV_ID, **self.cfg.env.kwargs(), render_mode="rgb_array")
        obs, _ = env.reset(seed=spec.seed, options={"turn_rate": spec.turn_rate,
                                                    "obstacle_prob": spec.obstacle_prob})
        act = ModelPolicy(path=self._model("bo"), mode=self.cfg.eval.policy_mode)([env],
                                                                                   [spec.seed])
        frames = []
        for t in range(max_frames * 2):
            obs, _, term, trunc, _ = env.step(act(obs[None], np.ones(1, bool))[0])
            if t % 2 == 0:
                frames.append(env.render())
            if term or trunc:
                break
        env.close()
        tmp = path.with_name("bo_hard.tmp.gif")
        iio.imwrite(tmp, np.stack(frames), duration=40, loop=0)
        os.replace(tmp, path)  # a kill mid-write leaves no half GIF that looks finished
        return path

    def report(self) -> dict:
        from bocurriculum.report.build import build_report

        return build_report(self.dir)


def run_study(cfg: StudyConfig, out: str | Path, progress: bool = True) -> Path:
    """Run (or resume) the whole study into ``out``; returns the report path."""
    study = Study(cfg, out, progress)
    study.open()
    study.baselines()
    study.search()
    study.evaluate()
    try:
        study.video()
    except ImportError as err:  # the fast renderer is needed for frames
        study.say(f"video skipped: {err}")
    paths = study.report()
    return Path(paths.get("report.md", study.dir / "report.md"))
