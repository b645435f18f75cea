"""One PPO training run under a curriculum, resumable, writing every artefact to a run directory.

Run directory::

    config.json        the resolved configuration (a rerun with another config is refused)
    curriculum.json    the curriculum
    episodes.csv       one row per training episode: episode, timestep, stage, psi, return, ...
    evaluations.csv    periodic validation (hard set, validation seeds): mean and std
    switches.json      stage switches with the episode and timestep they took effect
    tb/                TensorBoard logs
    checkpoint/        model + optimiser (SB3 zip) and counters, rewritten atomically
    model_best.zip     best model on validation
    model_final.zip    the final model
    summary.json       written last: the run is finished when it exists

Rerunning the same call on an interrupted run resumes from the last checkpoint (losing at most
the episodes since it); on a finished run it does nothing and returns the stored result.
"""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np

from bocurriculum.config import StudyConfig
from bocurriculum.curriculum import Curriculum, CurriculumSchedule, CurriculumWrapper
from bocurriculum.envs import ENV_ID
from bocurriculum.errors import ModelError, ResumeError
from bocurriculum.evaluation import SETTING_SETS, episode_specs, run_batch, summarize
from bocurriculum.training.policy import ModelPolicy, check_model_file
from bocurriculum.utils import ensure_dir, read_json, write_json_atomic, write_text_atomic

EPISODE_FIELDS = [
    "episode", "timestep", "stage", "turn_rate", "obstacle_prob", "return", "length",
    "tiles_visited", "tiles_total", "obstacles", "collisions", "grass_steps", "steps",
    "lap_complete",
]
EVAL_FIELDS = ["evaluation", "episode", "timestep", "return_mean", "return_std", "tiles_visited",
               "collisions", "lap_rate"]


@dataclass
class TrainResult:
    """What a finished run returns (and stores as ``summary.json``)."""

    run_dir: str
    scheme: str
    curriculum: dict
    learning_rate: float
    seed: int
    timesteps: int
    episodes: int
    wall_seconds: float
    final_model: str
    best_model: str
    best_validation: float
    evaluations: list[dict] = field(default_factory=list)
    switches: list[dict] = field(default_factory=list)
    resumed: int = 0

    def validation_means(self) -> list[float]:
        return [e["return_mean"] for e in self.evaluations]

    @classmethod
    def load(cls, run_dir: str | Path) -> TrainResult:
        """The stored result of a finished run.

        Raises:
            FileNotFoundError: if the run has no ``summary.json`` (it is not finished).
            ResumeError: if ``summary.json`` is damaged or cut off.
        """
        path = Path(run_dir) / "summary.json"
        fix = (f"restore it, or delete {Path(run_dir)} to train this run again (a finished "
               "run is never retrained over)")
        data = read_json(path, "the summary of a finished training run", fix)
        try:
            return cls(**data)
        except TypeError as err:
            raise ResumeError(f"{path} is not the summary of a training run ({err}); {fix}"
                              ) from err



def _read_log(path: Path, fields: list[str], keep: int) -> list[dict]:
    """The first ``keep`` complete rows of a run's CSV log (a row cut off by a kill has
    missing fields and is dropped).

    Raises:
        ResumeError: if rows are needed (``keep > 0``) and the file is not a readable CSV with
            the expected header.
    """
    if not path.exists():
        return []
    try:
        with path.open(newline="") as f:
            text = f.read()
        if ",".join(fields).startswith(text.rstrip("\r\n")):
            return []  # cut off before its first row
        reader = csv.DictReader(io.StringIO(text, newline=""))
        rows = list(reader)
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        problem = f"cannot be read: {getattr(err, 'strerror', None) or err}"
    else:
        if reader.fieldnames == fields:
            return [r for r in rows if None not in r and None not in r.values()][:keep]
        problem = "its header is not the expected one"
    if keep == 0:  # nothing of it is needed: it is rewritten
        return []
    raise ResumeError(
        f"{path} (the run's log of the rows before its checkpoint) is damaged or cut off "
        f"({problem}); restore it, or delete {path.parent / 'checkpoint'} to train this run "
        "again from its first episode"
    )


def _truncate_csv(path: Path, fields: list[str], keep: int) -> None:
    """Keep the header and the first ``keep`` rows (drop rows written after the checkpoint)."""
    rows = _read_log(path, fields, keep)
    tmp = path.with_suffix(".tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


def result_identity(config: StudyConfig) -> dict:
    """The configuration minus the fields that change where and how fast work runs but not
    its results (executor, parallelism, workers, device, threads): a run or study may be
    resumed with other values of these."""
    return strip_not_results(json.loads(json.dumps(config.to_dict())))


def strip_not_results(data: dict) -> dict:
    """``data`` (a config as plain dicts) without the fields of ``NOT_RESULTS``."""
    data = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
    for section, key in NOT_RESULTS:
        data.get(section, {}).pop(key, None)
    return data


NOT_RESULTS = (("search", "parallel"), ("search", "executor"), ("search", "ray_address"),
               ("eval", "workers"), ("eval", "batch_size"), ("train", "device"),
               ("train", "torch_threads"))


def track_seed_base(seed: int, resumed: int, n_envs: int) -> int:
    """First track seed of the training envs of ``seed`` after ``resumed`` resumes (env
    ``i`` gets this + ``i``).

    A first run uses ``seed * 10_000``, as always. Each resume draws a new base from
    ``SeedSequence([seed, resumed])``, so the tracks never repeat a previous segment's (the
    old ``resumed % 10`` scheme repeated after 10 resumes). Every base stays below
    1,000,000 - ``n_envs``, so training tracks never reach the test and validation seeds.
    """
    if resumed == 0:
        return seed * 10_000
    state = np.random.SeedSequence([seed, resumed]).generate_state(1, np.uint64)[0]
    return int(state % np.uint64(1_000_000 - n_envs))


def make_env(config: StudyConfig, schedule: CurriculumSchedule):
    """The training env stack: the racing env, driven by the curriculum schedule."""
    params = schedule.curriculum.params_at(0)
    env = gym.make(ENV_ID, **config.env.kwargs(), **params)
    return CurriculumWrapper(env, schedule)


def _callback_class():
    from stable_baselines3.common.callbacks import BaseCallback

    class RunCallback(BaseCallback):
        """Logs episodes, runs periodic validation, checkpoints, shows progress."""

        def __init__(self, run: _Run):
            super().__init__()
            self.run = run
            self._checkpoint_due = False

        def _on_rollout_start(self) -> None:
            # Between rollouts the model and optimiser are consistent: checkpoint here.
            if self._checkpoint_due:
                self.run.checkpoint(self.model)
                self._checkpoint_due = False

        def _on_step(self) -> bool:
            run = self.run
            for k in np.flatnonzero(self.locals["dones"]):
                info = self.locals["infos"][k]
                run.log_episode(info, self.num_timesteps)
                self.logger.record("curriculum/stage", info["stage"])
                n = run.episodes_logged
                if n % run.cfg.train.eval_every == 0:
                    run.validate(self.model, self.num_timesteps)
                    self.logger.record("validation/return_mean", run.evaluations[-1]["return_mean"])
                if n % run.cfg.train.checkpoint_every == 0:
                    self._checkpoint_due = True
            return True

    return RunCallback


class _Run:
    """State of one run directory during training."""

    def __init__(self, cfg: StudyConfig, curriculum: Curriculum, run_dir: Path, scheme: str,
                 progress: bool):
        self.cfg = cfg
        self.curriculum = curriculum
        self.dir = run_dir
        self.scheme = scheme
        self.schedule = CurriculumSchedule(curriculum)
        self.episodes_logged = 0
        self.evaluations: list[dict] = []
        self.best_validation = -np.inf
        self.elapsed = 0.0
        self.resumed = 0
        self._recent: list[float] = []
        self._episodes_file = None
        self._bar = None
        self.progress = progress
        # Validation: the setting's hard set, on validation seeds (never the test seeds).
        self.validation_specs = episode_specs(
            SETTING_SETS[cfg.setting].hard, cfg.train.eval_episodes, "validation")

    # -- bookkeeping
    def open_logs(self) -> None:
        _truncate_csv(self.dir / "episodes.csv", EPISODE_FIELDS, self.episodes_logged)
        _truncate_csv(self.dir / "evaluations.csv", EVAL_FIELDS, len(self.evaluations))
        self._episodes_file = (self.dir / "episodes.csv").open("a", newline="")
        self._episodes = csv.DictWriter(self._episodes_file, fieldnames=EPISODE_FIELDS)
        from tqdm.auto import tqdm

        self._bar = tqdm(
            total=self.cfg.train.episodes, initial=self.episodes_logged, unit="ep",
            desc=f"train {self.scheme}", disable=not self.progress, dynamic_ncols=True,
        )

    def close_logs(self) -> None:
        if self._episodes_file:
            self._episodes_file.close()
        if self._bar is not None:
            self._bar.close()

    def log_episode(self, info: dict, timestep: int) -> None:
        ep = info["episode"]
        row = {
            "episode": self.episodes_logged, "timestep": timestep, "stage": info["stage"],
            "turn_rate": info["turn_rate"], "obstacle_prob": info["obstacle_prob"],
            "return": round(float(ep["r"]), 4), "length": int(ep["l"]),
            **{k: info[k] for k in ("tiles_visited", "tiles_total", "obstacles", "collisions",
                                    "grass_steps", "steps", "lap_complete")},
        }
        self._episodes.writerow(row)
        self._episodes_file.flush()
        self.episodes_logged += 1
        self._recent = (self._recent + [row["return"]])[-10:]
        self._bar.update(1)
        self._bar.set_postfix(stage=info["stage"], ret=f"{np.mean(self._recent):.0f}")

    def validate(self, model, timestep: int) -> None:
        """Deterministic policy on the validation episodes of the hard set."""
        results = run_batch(
            self.validation_specs, ModelPolicy(model=model, mode=self.cfg.eval.policy_mode),
            self.cfg.env.kwargs(),
        )
        s = summarize(results)
        row = {
            "evaluation": len(self.evaluations), "episode": self.episodes_logged,
            "timestep": timestep, **{k: round(s[k], 4) for k in
                                     ("return_mean", "return_std", "tiles_visited", "collisions",
                                      "lap_rate")},
        }
        self.evaluations.append(row)
        with (self.dir / "evaluations.csv").open("a", newline="") as f:
            csv.DictWriter(f, fieldnames=EVAL_FIELDS).writerow(row)
        if row["return_mean"] > self.best_validation:
            self.best_validation = row["return_mean"]
            self._save_model(model, self.dir / "model_best.zip")

    @staticmethod
    def _save_model(model, path: Path) -> None:
        tmp = path.with_name(path.stem + ".tmp.zip")
        model.save(tmp)
        os.replace(tmp, path)

    def checkpoint(self, model) -> None:
        """Model, optimiser, best model and counters. The model file is named by its timestep
        and ``state.json`` (written last, atomically) names it, so a kill at any moment leaves
        a consistent pair; older model files are removed afterwards."""
        ck = self.dir / "checkpoint"
        ck.mkdir(exist_ok=True)
        name = f"model-{model.num_timesteps}.zip"
        self._save_model(model, ck / name)
        if (self.dir / "model_best.zip").exists():
            shutil.copyfile(self.dir / "model_best.zip", ck / "model_best.tmp.zip")
            os.replace(ck / "model_best.tmp.zip", ck / f"best-{model.num_timesteps}.zip")
        write_json_atomic(self.dir / "switches.json", [asdict(s) for s in self.schedule.switches])
        write_json_atomic(ck / "state.json", {
            "model": name,
            "best": f"best-{model.num_timesteps}.zip",
            "num_timesteps": int(model.num_timesteps),
            "schedule": self.schedule.state_dict(),
            "episodes_logged": self.episodes_logged,
            "evaluations": self.evaluations,
            "best_validation": self.best_validation,
            "elapsed": self.elapsed + (time.perf_counter() - self._t0),
            "resumed": self.resumed,
        })
        for old in ck.glob("*.zip"):
            if old.name not in (name, f"best-{model.num_timesteps}.zip"):
                old.unlink()

    def restore(self) -> bool:
        state_path = self.dir / "checkpoint" / "state.json"
        if not state_path.exists():
            return False
        state = self._read_state(state_path)
        if state is None:
            return False
        self.checkpoint_model = self.dir / "checkpoint" / state["model"]
        best = self.dir / "checkpoint" / state["best"]
        if best.exists():  # the best model of this timeline, not one saved after the checkpoint
            shutil.copyfile(best, self.dir / "model_best.zip")
        self.schedule.load_state_dict(state["schedule"])
        self.episodes_logged = state["episodes_logged"]
        self.evaluations = state["evaluations"]
        self.best_validation = state["best_validation"]
        self.elapsed = state["elapsed"]
        self.resumed = state["resumed"] + 1
        return True

    def _read_state(self, state_path: Path) -> dict | None:
        """The checkpoint's state, or None (with a warning) when it or the model it names
        is damaged: the run is unfinished, so it safely restarts from its first episode."""
        keys = ("model", "best", "schedule", "episodes_logged", "evaluations",
                "best_validation", "elapsed", "resumed")
        problem = None
        try:
            state = json.loads(state_path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            problem = f"{state_path} is damaged or cut off ({err})"
        else:
            if not isinstance(state, dict) or any(k not in state for k in keys):
                problem = f"{state_path} is not a checkpoint state"
            else:
                try:
                    check_model_file(state_path.parent / str(state["model"]))
                except ModelError as err:
                    problem = f"the checkpoint model is unusable: {err}"
        if problem is None:
            return state
        print(f"warning: {problem}; restarting the unfinished run {self.dir} from its first "
              "episode", file=sys.stderr)
        return None


def _stored_config(run_dir: Path) -> dict | None:
    """``config.json`` of a run directory, None if there is none.

    Raises:
        ResumeError: if it is damaged, cut off or not a run's configuration.
    """
    cfg_path = run_dir / "config.json"
    if not cfg_path.exists():
        return None
    fix = (f"restore it, or delete {run_dir} (or use another --out directory) to train "
           "from scratch")
    stored = read_json(cfg_path, "the configuration of the run in it", fix)
    if not isinstance(stored, dict) or not isinstance(stored.get("study"), dict):
        raise ResumeError(f"{cfg_path} is not the configuration of a training run; {fix}")
    return stored


def check_run_dir(run_dir: str | Path) -> None:
    """Check, before any work starts, the files a rerun of :func:`train` will read from
    ``run_dir``: its ``config.json``, ``summary.json`` and, for an unfinished run, the logs
    its checkpoint needs. A damaged checkpoint is not an error (the run restarts).

    Raises:
        ResumeError: naming the damaged file and what to do.
    """
    run_dir = Path(run_dir)
    _stored_config(run_dir)
    if (run_dir / "summary.json").exists():
        TrainResult.load(run_dir)
        return
    try:
        state = json.loads((run_dir / "checkpoint" / "state.json").read_text())
        keep = int(state["episodes_logged"]), len(state["evaluations"])
    except (OSError, ValueError, KeyError, TypeError):
        return  # no (readable) checkpoint: the logs are rewritten from the first episode
    _read_log(run_dir / "episodes.csv", EPISODE_FIELDS, keep[0])
    _read_log(run_dir / "evaluations.csv", EVAL_FIELDS, keep[1])


def train(
    config: StudyConfig,
    curriculum: Curriculum,
    run_dir: str | Path,
    *,
    learning_rate: float | None = None,
    scheme: str = "curriculum",
    seed: int | None = None,
    progress: bool = True,
) -> TrainResult:
    """Train PPO under ``curriculum`` (a single-stage one for a fixed ``psi``) into ``run_dir``.

    Args:
        config: the study configuration (env, ppo and train sections are used).
        curriculum: stages in episodes (or timesteps); its budget should be
            ``config.train.episodes`` for episode curricula.
        run_dir: where every artefact goes; an interrupted run there is resumed.
        learning_rate: defaults to ``config.ppo.learning_rate``.
        scheme: a label for logs (``default``, ``manual``, ``bo-trial-3`` ...).
        seed: defaults to ``config.train.seed``.
        progress: show a progress bar.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    run_dir = ensure_dir(run_dir, "run directory")
    lr = config.ppo.learning_rate if learning_rate is None else float(learning_rate)
    seed = config.train.seed if seed is None else int(seed)
    resolved = {"study": result_identity(config), "curriculum": curriculum.to_dict(),
                "learning_rate": lr, "seed": seed, "scheme": scheme}
    resolved = json.loads(json.dumps(resolved))  # tuples -> lists, as stored
    cfg_path = run_dir / "config.json"
    stored = _stored_config(run_dir)
    if stored is not None:
        stored["study"] = strip_not_results(stored["study"])
        if stored != resolved:
            diff = sorted(k for k in resolved if stored.get(k) != resolved[k])
            raise ResumeError(
                f"{run_dir} holds a run with a different configuration (differs in {diff}); "
                "use another --out directory or delete it"
            )
    else:
        write_json_atomic(cfg_path, resolved)
    cur_path = run_dir / "curriculum.json"
    cur_text = curriculum.to_json()
    if not cur_path.exists() or cur_path.read_bytes() != cur_text.encode():
        write_text_atomic(cur_path, cur_text)  # as curriculum.save, never rewriting the same
    if (run_dir / "summary.json").exists():
        if progress:
            print(f"{run_dir}: already finished, nothing to do")
        return TrainResult.load(run_dir)

    check_run_dir(run_dir)  # damaged logs fail here, before anything is rewritten
    torch.set_num_threads(config.train.torch_threads)
    run = _Run(config, curriculum, run_dir, scheme, progress)
    resuming = run.restore()
    venv = VecMonitor(DummyVecEnv(
        [lambda: make_env(config, run.schedule) for _ in range(config.train.n_envs)]
    ))
    total = config.total_timesteps
    if resuming:
        model = PPO.load(run.checkpoint_model, env=venv, device=config.train.device)
        model.set_random_seed(seed + 7919 * run.resumed)
        if progress:
            print(f"{run_dir}: resuming at episode {run.episodes_logged}, "
                  f"timestep {model.num_timesteps}")
    else:
        policy = "CnnPolicy" if config.env.obs_type == "pixels" else "MlpPolicy"
        policy_kwargs = {"log_std_init": config.ppo.log_std_init}
        if policy == "MlpPolicy":
            policy_kwargs["net_arch"] = list(config.ppo.net_arch)
        p = config.ppo
        model = PPO(
            policy, venv, learning_rate=lr, n_steps=p.n_steps, batch_size=p.batch_size,
            n_epochs=p.n_epochs, gamma=p.gamma, gae_lambda=p.gae_lambda, clip_range=p.clip_range,
            ent_coef=p.ent_coef, vf_coef=p.vf_coef, max_grad_norm=p.max_grad_norm,
            policy_kwargs=policy_kwargs, tensorboard_log=str(run_dir / "tb"), seed=seed,
            device=config.train.device, verbose=0,
        )
    # After SB3's set_random_seed (which seeds the envs with seed + rank): track seeds of
    # their own per training seed, fresh after each resume so it does not replay its tracks.
    venv.seed(track_seed_base(seed, run.resumed, config.train.n_envs))
    run.open_logs()
    run._t0 = time.perf_counter()
    try:
        model.learn(
            total_timesteps=max(total - model.num_timesteps, 0), callback=_callback_class()(run),
            reset_num_timesteps=False, tb_log_name="ppo",
        )
        # A last validation unless the last periodic one is recent (it would nearly repeat).
        last = run.evaluations[-1]["episode"] if run.evaluations else -10**9
        if run.episodes_logged - last >= max(1, config.train.eval_every // 2):
            run.validate(model, model.num_timesteps)
    finally:
        run.close_logs()
        venv.close()
    run._save_model(model, run_dir / "model_final.zip")
    if not (run_dir / "model_best.zip").exists():  # pragma: no cover - validate() writes it
        run._save_model(model, run_dir / "model_best.zip")
    write_json_atomic(run_dir / "switches.json", [asdict(s) for s in run.schedule.switches])
    result = TrainResult(
        run_dir=str(run_dir), scheme=scheme, curriculum=curriculum.to_dict(), learning_rate=lr,
        seed=seed, timesteps=int(model.num_timesteps), episodes=run.episodes_logged,
        wall_seconds=round(run.elapsed + time.perf_counter() - run._t0, 2),
        final_model=str(run_dir / "model_final.zip"), best_model=str(run_dir / "model_best.zip"),
        best_validation=float(run.best_validation), evaluations=run.evaluations,
        switches=[asdict(s) for s in run.schedule.switches], resumed=run.resumed,
    )
    write_json_atomic(run_dir / "summary.json", asdict(result))
    return result
