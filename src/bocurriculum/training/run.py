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

A resumed run continues exactly as the uninterrupted run would have: the checkpoint holds,
besides model and optimiser, the random-generator states (Python, NumPy, torch) and a record
of each env's episode in progress (its reset and actions so far,
:meth:`CurriculumWrapper.episode_record`), which the resume replays to rebuild the envs bit
for bit. Its final model and logs equal an uninterrupted run's.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import pickle
import random
import shutil
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from bocurriculum import numerics
from bocurriculum.artefacts import RUN_SUMMARY_FORMAT, run_summary_from_json
from bocurriculum.config import Score, StudyConfig, strip_not_results
from bocurriculum.curriculum import Curriculum, CurriculumSchedule, StageSampler
from bocurriculum.curriculum.sampler import build_sampler, sampler_class
from bocurriculum.errors import ModelError, ResumeError
from bocurriculum.evaluation import episode_specs, run_batch, summarize
from bocurriculum.seeds import TRACK_SEED_STRIDE, TRAINING_TRACKS_END
from bocurriculum.training.policy import ModelPolicy, check_model_file, unchecked_distributions
from bocurriculum.training.prefixes import PrefixStore
from bocurriculum.utils import (
    atomic_path,
    ensure_dir,
    read_json,
    write_bytes_atomic,
    write_json_atomic,
    write_text_atomic,
)


def episode_fields(family) -> list[str]:
    """The columns of ``episodes.csv`` for an env of ``family``: counters, stage, the
    episode's parameters, return, length, then the family's metrics read from ``info``."""
    return ["episode", "timestep", "stage", *family.param_names, "return", "length",
            *(m.name for m in family.metrics if m.derive is None)]


def eval_fields(family, score: str = "return") -> list[str]:
    """The columns of ``evaluations.csv``: counters, the return's mean and std, then the
    family's validation metrics, then the run's score (``study.score``) where it is a metric
    not among them."""
    extra = () if score in ("return", *family.validation_metrics) else (score,)
    return ["evaluation", "episode", "timestep", "return_mean", "return_std",
            *family.validation_metrics, *extra]


def _default_family():
    from bocurriculum.families import get_family

    return get_family()


#: The logs' columns for the default family (CarRacing).
EPISODE_FIELDS = episode_fields(_default_family())
EVAL_FIELDS = eval_fields(_default_family())


@dataclass
class TrainResult:
    """What a finished run returns (and stores as ``summary.json``; its format is the study's
    to record, ``study.json``'s ``formats``, and its migrations are
    :func:`bocurriculum.artefacts.run_summary_from_json`'s)."""

    FORMAT: ClassVar[int] = RUN_SUMMARY_FORMAT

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
    fingerprint: dict = field(default_factory=dict)
    """What the numbers depend on (bocurriculum.numerics.fingerprint); empty in runs from
    before fingerprints."""
    forked_episodes: int = 0
    """Episodes taken from another run's checkpoint (a shared training prefix,
    :mod:`bocurriculum.training.prefixes`); 0 when the run trained all of its own."""

    def validation_means(self) -> list[float]:
        return [e["return_mean"] for e in self.evaluations]

    def validation_scores(self, key: str = "return_mean") -> list[float]:
        """Every periodic validation's value of ``key`` (``Score.key``: the return's mean or
        a metric's summary column)."""
        return [e[key] for e in self.evaluations]

    @classmethod
    def from_json(cls, data: Any, format: int = 0) -> TrainResult:
        """A ``summary.json`` of version ``format`` (0: written before formats, or by a run
        outside a study: read in every shape this package wrote)."""
        return cls(**run_summary_from_json(data, format))

    @classmethod
    def load(cls, run_dir: str | Path, format: int = 0) -> TrainResult:
        """The stored result of a finished run, its ``summary.json`` of version ``format``
        (a study's runs: ``StudyLayout.format_of("run_summary")``).

        Raises:
            FileNotFoundError: if the run has no ``summary.json`` (it is not finished).
            ResumeError: if ``summary.json`` is damaged or cut off.
        """
        path = Path(run_dir) / "summary.json"
        fix = (f"restore it, or delete {Path(run_dir)} to train this run again (a finished "
               "run is never retrained over)")
        data = read_json(path, "the summary of a finished training run", fix)
        try:
            return cls.from_json(data, format)
        except (TypeError, ValueError) as err:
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
    with atomic_path(path) as tmp, tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)


def track_seed_base(seed: int, resumed: int, n_envs: int) -> int:
    """First track seed of the training envs of ``seed`` after ``resumed`` resumes (env
    ``i`` gets this + ``i``).

    A first run uses ``seed * TRACK_SEED_STRIDE`` (10,000), as always. Each resume draws a new base from
    ``SeedSequence([seed, resumed])``, so the tracks never repeat a previous segment's (the
    old ``resumed % 10`` scheme repeated after 10 resumes). Every base stays below
    ``TRAINING_TRACKS_END - n_envs`` (bocurriculum.seeds), so training tracks never reach the
    test and validation seeds.
    """
    if resumed == 0:
        return seed * TRACK_SEED_STRIDE
    state = np.random.SeedSequence([seed, resumed]).generate_state(1, np.uint64)[0]
    return int(state % np.uint64(TRAINING_TRACKS_END - n_envs))


def make_env(config: StudyConfig, sampler: StageSampler | CurriculumSchedule):
    """The training env stack: the family's env, wrapped by the run's ``sampler``
    (:meth:`StageSampler.wrap`), which picks every episode's stage. A
    :class:`CurriculumSchedule` given instead stands for its curriculum's sampler, built on
    it without a run (Syllabus's refuse: they are built once per run, with its config)."""
    if isinstance(sampler, CurriculumSchedule):
        sampler = build_sampler(sampler)
    family = config.family
    params = sampler.curriculum.params_at(0)
    kwargs = config.env.kwargs()
    # The env itself, without the passive checker and order enforcer gym.make puts around
    # it (the registration adds no time limit): CarRacing checks its own actions and
    # refuses a step before reset, and the two layers cost ~1% of training
    # (disable_env_checker also skips the checker's one-time checks at creation).
    if family.apply == "rebuild":
        env = family.make(params, kwargs)
        rebuild = lambda p: family.make(p, kwargs)
    else:
        env = family.make(None, kwargs)  # its parameters come at each reset
        rebuild = None
    return sampler.wrap(env, rebuild=rebuild, rng_attrs=family.rng_attrs,
                        params=params if rebuild else None)


def _callback_classes():
    """The run's own Stable-Baselines3 callbacks, in the order they are called at every
    step: the episode log, the periodic validation, the exact checkpoints."""
    from stable_baselines3.common.callbacks import BaseCallback

    class _RunCallback(BaseCallback):
        def __init__(self, run: _Run):
            super().__init__()
            self.run = run

    class EpisodeLogCallback(_RunCallback):
        """Writes every finished episode to ``episodes.csv`` (and the progress bar), and
        notes the episode counts this step reached (:attr:`_Run.reached`), which the
        validation and the checkpoints count."""

        def _on_step(self) -> bool:
            run = self.run
            run.reached = []
            for k in np.flatnonzero(self.locals["dones"]):
                info = self.locals["infos"][k]
                run.log_episode(info, self.num_timesteps)
                self.logger.record("curriculum/stage", info["stage"])
                run.reached.append(run.episodes_logged)
            return True

    class ValidationCallback(_RunCallback):
        """Validates the policy after every ``train.eval_every`` episodes (the validation
        row names the episode it followed), keeping ``model_best`` by the run's score."""

        def _on_step(self) -> bool:
            run = self.run
            for n in run.reached:
                if n % run.cfg.train.eval_every == 0:
                    run.validate(self.model, self.num_timesteps, episode=n)
                    self.logger.record("validation/return_mean",
                                       run.evaluations[-1]["return_mean"])
            return True

    class CheckpointCallback(_RunCallback):
        """After every ``train.checkpoint_every`` episodes, checkpoints the run exactly at
        the next rollout's start (model and optimiser are consistent there), refusing
        non-finite weights first."""

        def __init__(self, run: _Run):
            super().__init__(run)
            self._due = False

        def _on_rollout_start(self) -> None:
            # Without torch.distributions' checks (unchecked_distributions) a diverged update
            # no longer fails at the next Normal: refuse non-finite weights here, before any
            # checkpoint.
            policy = self.model.policy
            if not all(bool(p.isfinite().all()) for p in policy.parameters()):
                raise FloatingPointError(
                    f"{self.run.dir}: PPO's policy weights are no longer finite (NaN or inf) "
                    "after an update; lower ppo.learning_rate or ppo.max_grad_norm and retrain "
                    "(the last checkpoint, if any, is from before)")
            if self._due:
                self.run.checkpoint(self.model, self.model.get_env())
                self._due = False

        def _on_step(self) -> bool:
            every = self.run.cfg.train.checkpoint_every
            if any(n % every == 0 for n in self.run.reached):
                self._due = True
            return True

    return EpisodeLogCallback, ValidationCallback, CheckpointCallback


class _Run:
    """State of one run directory during training."""

    def __init__(self, cfg: StudyConfig, curriculum: Curriculum, run_dir: Path, scheme: str,
                 progress: bool, seed: int = 0):
        self.cfg = cfg
        self.curriculum = curriculum
        self.dir = run_dir
        self.scheme = scheme
        self.schedule = CurriculumSchedule(curriculum, seed=seed)
        self.episodes_logged = 0
        self.reached: list[int] = []  # the episode counts the current step reached
        self.evaluations: list[dict] = []
        self.score = cfg.score
        self.best_validation = -self.score.sign * np.inf
        self.elapsed = 0.0
        self.resumed = 0
        self.replay: dict | None = None
        self.sampler: StageSampler | None = None  # picks every episode's stage (train)
        self.prefixes = None  # the run's PrefixStore, where it shares a training prefix
        self.forked: dict | None = None  # what it forked from (restore)
        self._recent: list[float] = []
        self._episodes_file = None
        self._bar = None
        self.progress = progress
        self.family = cfg.family
        self.episode_fields = episode_fields(self.family)
        self.eval_fields = eval_fields(self.family, self.score.name)
        # Validation: the setting's hard set, on validation seeds (never the test seeds).
        self.validation_specs = episode_specs(
            self.family.eval_set(self.family.sets_of(cfg.setting).hard), cfg.train.eval_episodes,
            "validation")

    # -- bookkeeping
    def open_logs(self) -> None:
        _truncate_csv(self.dir / "episodes.csv", self.episode_fields, self.episodes_logged)
        _truncate_csv(self.dir / "evaluations.csv", self.eval_fields, len(self.evaluations))
        self._episodes_file = (self.dir / "episodes.csv").open("a", newline="")
        self._episodes = csv.DictWriter(self._episodes_file, fieldnames=self.episode_fields)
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
        psi = info.get("psi") or {}
        family = self.family
        row = {
            "episode": self.episodes_logged, "timestep": timestep, "stage": info["stage"],
            **{n: psi[n] if n in psi else info.get(n, family.defaults[n])
               for n in family.param_names},
            "return": round(float(ep["r"]), 4), "length": int(ep["l"]),
            **{m.name: info[m.name] for m in family.metrics if m.derive is None},
        }
        self._episodes.writerow(row)
        self._episodes_file.flush()
        self.episodes_logged += 1
        self._recent = (self._recent + [row["return"]])[-10:]
        self._bar.update(1)
        self._bar.set_postfix(stage=info["stage"], ret=f"{np.mean(self._recent):.0f}")

    def validate(self, model, timestep: int, episode: int | None = None) -> None:
        """The policy on the validation episodes of the hard set, after ``episode``
        training episodes (default: every one logged so far)."""
        results = run_batch(
            self.validation_specs, ModelPolicy(model=model, mode=self.cfg.eval.policy_mode),
            self.cfg.env.kwargs(), self.family,
        )
        s = summarize(results, self.family)
        row = {
            "evaluation": len(self.evaluations),
            "episode": self.episodes_logged if episode is None else episode,
            "timestep": timestep, **{k: round(s[k], 4) for k in self.eval_fields[3:]},
        }
        self.evaluations.append(row)
        with (self.dir / "evaluations.csv").open("a", newline="") as f:
            csv.DictWriter(f, fieldnames=self.eval_fields).writerow(row)
        if self.score.oriented(row[self.score.key]) > self.score.oriented(self.best_validation):
            self.best_validation = row[self.score.key]
            self._save_model(model, self.dir / "model_best.zip")

    @staticmethod
    def _save_model(model, path: Path) -> None:
        with atomic_path(path) as tmp:
            model.save(tmp)

    def checkpoint(self, model, venv) -> None:
        """Model, optimiser, best model, counters and the replay state (random generators and
        episodes in progress, :func:`rollout_state`). Files are named by their timestep and
        ``state.json`` (written last, atomically) names them, so a kill at any moment leaves a
        consistent set; older files are removed afterwards."""
        ck = self.dir / "checkpoint"
        ck.mkdir(exist_ok=True)
        name = f"model-{model.num_timesteps}.zip"
        self._save_model(model, ck / name)
        replay = f"replay-{model.num_timesteps}.pkl"
        state = rollout_state(model, venv)
        state.update(self.sampler.state())  # e.g. Syllabus's curriculum, idle here
        write_bytes_atomic(ck / replay, pickle.dumps(state))
        if (self.dir / "model_best.zip").exists():
            with atomic_path(ck / f"best-{model.num_timesteps}.zip") as tmp:
                shutil.copyfile(self.dir / "model_best.zip", tmp)
        write_json_atomic(self.dir / "switches.json", [asdict(s) for s in self.schedule.switches])
        state = {
            "model": name,
            "best": f"best-{model.num_timesteps}.zip",
            "replay": replay,
            "num_timesteps": int(model.num_timesteps),
            "schedule": self.schedule.state_dict(),
            "episodes_logged": self.episodes_logged,
            "evaluations": self.evaluations,
            "best_validation": self.best_validation,
            "elapsed": self.elapsed + (time.perf_counter() - self._t0),
            "resumed": self.resumed,
        }
        write_json_atomic(ck / "state.json", state)
        keep = (name, f"best-{model.num_timesteps}.zip", replay)
        for old in (*ck.glob("*.zip"), *ck.glob("*.pkl")):
            if old.name not in keep:
                old.unlink()
        if self.prefixes is not None:  # a prefix other runs of this seed may start from
            self.prefixes.publish(self.dir, state, self.schedule.episodes)

    def restore(self) -> bool:
        state_path = self.dir / "checkpoint" / "state.json"
        if not state_path.exists():
            return False
        state = self._read_state(state_path)
        if state is None:
            return False
        self.checkpoint_model = self.dir / "checkpoint" / state["model"]
        replay = state.get("replay")
        self.replay = self._read_replay(self.dir / "checkpoint" / str(replay)) if replay else None
        best = self.dir / "checkpoint" / state["best"]
        if best.exists():  # the best model of this timeline, not one saved after the checkpoint
            shutil.copyfile(best, self.dir / "model_best.zip")
        self.schedule.load_state_dict(state["schedule"])
        self.episodes_logged = state["episodes_logged"]
        self.evaluations = state["evaluations"]
        self.best_validation = state["best_validation"]
        self.elapsed = state["elapsed"]
        # a fork starts the run, it does not resume it (PrefixStore.fork_into)
        self.forked = state.get("fork")
        self.resumed = state["resumed"] + (0 if self.forked else 1)
        return True

    def _read_replay(self, path: Path) -> dict | None:
        """The checkpoint's replay state, None (with a warning) if it is missing or damaged:
        the run then resumes on fresh tracks and random streams (as checkpoints written
        before replay states did)."""
        if path.name == "":
            return None
        try:
            state = pickle.loads(path.read_bytes())
            if not isinstance(state, dict) or not {"rng", "envs", "monitor"} <= set(state):
                raise ValueError("not a replay state")
            return state
        except (OSError, ValueError, EOFError, pickle.UnpicklingError, AttributeError) as err:
            print(f"warning: {path} is unusable ({err}); the run {self.dir} resumes on fresh "
                  "tracks, so it will not match an uninterrupted run", file=sys.stderr)
            return None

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


def _curriculum_envs(venv) -> list:
    """The training envs (their sampler's wrappers: CurriculumWrapper, or SyllabusEnv for
    Syllabus's samplings): each records its episode in progress and replays it."""
    envs = venv.venv.envs  # VecMonitor(LockstepVecEnv([CurriculumWrapper, ...]))
    if not all(hasattr(e, "episode_record") and hasattr(e, "replay") for e in envs):
        raise TypeError("training envs must be CurriculumWrappers or SyllabusEnvs (see "
                        "make_env)")
    return envs


def _obs_digest(obs) -> str:
    return hashlib.sha256(np.ascontiguousarray(obs).tobytes()).hexdigest()


def rollout_state(model, venv) -> dict:
    """What a resume needs, besides the model, to continue the run exactly: the global random
    generators, each env's episode in progress, VecMonitor's running episode sums, and a
    digest of the observation the next step starts from (to check the replay)."""
    import torch

    return {
        "rng": {"python": random.getstate(), "numpy": np.random.get_state(),
                "torch": torch.get_rng_state().numpy()},
        "envs": [e.episode_record() for e in _curriculum_envs(venv)],
        "monitor": {"returns": venv.episode_returns.tolist(),
                    "lengths": venv.episode_lengths.tolist()},
        "last_obs": _obs_digest(model._last_obs),
    }


def restore_rollout(model, venv, state: dict) -> bool:
    """Replay the recorded episodes into ``venv``'s (fresh) envs and restore the random
    generators, so that ``model.learn`` continues where the checkpoint was taken. Returns
    False, leaving the model to reset the envs, where the replayed observations do not match
    the recorded digest (the envs differ from the ones that wrote the checkpoint)."""
    import torch

    envs = _curriculum_envs(venv)
    if len(envs) != len(state["envs"]):
        return False
    obs = [env.replay(rec)[0] for env, rec in zip(envs, state["envs"], strict=True)]
    last_obs = np.stack(obs).astype(venv.observation_space.dtype, copy=False)
    if _obs_digest(last_obs) != state["last_obs"]:
        return False
    model._last_obs = last_obs
    model._last_episode_starts = np.array([not rec["actions"] for rec in state["envs"]])
    venv.episode_returns = np.array(state["monitor"]["returns"], dtype=np.float32)
    venv.episode_lengths = np.array(state["monitor"]["lengths"], dtype=np.int64)
    rng = state["rng"]
    random.setstate(rng["python"])
    np.random.set_state(rng["numpy"])
    torch.set_rng_state(torch.from_numpy(np.asarray(rng["torch"], dtype=np.uint8)))
    return True


def _forked_episodes(run_dir: Path) -> int:
    """Episodes the run took from a shared prefix (``forked.json``), 0 if it forked none."""
    try:
        return int(json.loads((run_dir / "forked.json").read_text())["episodes"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0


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
    from bocurriculum.families import get_family

    stored = _stored_config(run_dir)["study"]
    family = get_family(stored.get("env", {}).get("family"))
    _read_log(run_dir / "episodes.csv", episode_fields(family), keep[0])
    _read_log(run_dir / "evaluations.csv", eval_fields(family, Score.from_config(stored).name),
              keep[1])


def train(
    config: StudyConfig,
    curriculum: Curriculum,
    run_dir: str | Path,
    *,
    learning_rate: float | None = None,
    scheme: str = "curriculum",
    seed: int | None = None,
    progress: bool = True,
    callbacks: Sequence[Any] | None = None,
    prefixes: str | Path | None = None,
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
        callbacks: your Stable-Baselines3 callbacks (``BaseCallback`` instances), called
            after the package's own at every step (which switches the curriculum stages,
            logs episodes, validates and checkpoints), and after those that
            ``config.train.callbacks`` names (one fresh instance each). They are not part
            of the run's identity: a resumed run calls them from the resume on. One that
            stops training early (``_on_step`` returning ``False``) ends the run short of
            its budget. One with a ``set_run`` method is given the run's
            :class:`~bocurriculum.training.callbacks.RunInfo` before training starts.
        prefixes: a prefix store (a study's ``STUDY/prefixes``): with
            ``train.share_prefixes`` the run starts from the checkpoint of another run that
            trained identically so far, and offers its own first-stage checkpoints to others
            (:mod:`bocurriculum.training.prefixes`; the numbers are the same either way).

    Raises:
        TypeError: if a callback is not a Stable-Baselines3 ``BaseCallback``.
    """
    sampler_class(curriculum.sampling).check(config.family)  # before anything is written
    if config.train.unit == "timesteps":  # the stages keep their share of the timesteps
        curriculum = curriculum.in_timesteps(config.total_timesteps)
    config.family.check_curriculum(curriculum)  # names and ranges: the env family's
    extra = _checked_callbacks(callbacks)
    run_dir = ensure_dir(run_dir, "run directory")
    lr = config.ppo.learning_rate if learning_rate is None else float(learning_rate)
    seed = config.train.seed if seed is None else int(seed)
    resolved = _claim_run_dir(run_dir, config, curriculum, lr, seed, scheme)
    if (run_dir / "summary.json").exists():
        if progress:
            print(f"{run_dir}: already finished, nothing to do")
        return TrainResult.load(run_dir)

    check_run_dir(run_dir)  # damaged logs fail here, before anything is rewritten
    fp = _pinned_fingerprint(config, run_dir)
    run = _Run(config, curriculum, run_dir, scheme, progress, seed)
    model, venv = _build_or_restore(run, resolved, lr, seed, prefixes)
    try:
        _learn(run, model, resolved, extra)
    finally:
        run.close_logs()
        venv.close()
    return _finish(run, model, lr, seed, fp)


def _checked_callbacks(callbacks: Sequence[Any] | None) -> list:
    """The user's callbacks, each a Stable-Baselines3 ``BaseCallback``."""
    from stable_baselines3.common.callbacks import BaseCallback

    extra = list(callbacks or [])
    for i, cb in enumerate(extra):
        if not isinstance(cb, BaseCallback):
            raise TypeError(f"callbacks[{i}] must be a stable_baselines3 BaseCallback; got "
                            f"{type(cb).__name__}")
    return extra


def _claim_run_dir(run_dir: Path, config: StudyConfig, curriculum: Curriculum, lr: float,
                   seed: int, scheme: str) -> dict:
    """The run's resolved configuration, written as ``config.json`` (a directory holding
    another is refused), and its ``curriculum.json``."""
    resolved = {"study": config.identity(), "curriculum": curriculum.to_dict(),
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
    return resolved


def _pinned_fingerprint(config: StudyConfig, run_dir: Path) -> dict:
    """Pins the numerics in this process, and the fingerprint of what the run's numbers
    depend on (the same as its earlier sessions', unless allowed otherwise)."""
    numerics.apply(config.train.numerics)
    numerics.configure_torch(config.train.numerics, config.train.torch_threads)
    fp = numerics.fingerprint(config.train.device)
    for line in numerics.warnings_for(fp):
        print(f"warning: {line}", file=sys.stderr)
    numerics.check_same(run_dir / "fingerprint.json", fp, f"the training run in {run_dir}")
    return fp


def _build_or_restore(run: _Run, resolved: dict, lr: float, seed: int,
                      prefixes: str | Path | None):
    """The run's sampler, envs and model: new, forked from a shared prefix, or restored
    from its checkpoint (exactly, replaying the envs' episodes in progress, where the
    checkpoint allows). Returns ``(model, venv)``."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from bocurriculum.training.vec_env import LockstepVecEnv

    config, run_dir = run.cfg, run.dir
    if config.train.share_prefixes:
        run.prefixes = PrefixStore.for_run(prefixes, resolved["study"], lr, seed,
                                           run.curriculum)
    if run.prefixes is not None and not (run_dir / "checkpoint" / "state.json").exists():
        forked = run.prefixes.fork_into(run_dir)
        if forked is not None:
            write_json_atomic(run_dir / "forked.json", forked)
    resuming = run.restore()
    # The sampler, built before the envs (Syllabus's thread starts at their first reset, once
    # the model exists); resuming, it starts from the checkpoint's state.
    sampler = run.sampler = build_sampler(run.schedule, config, run.resumed)
    if resuming and not sampler.restore(run.replay):
        print(f"warning: {run_dir}: the checkpoint holds no state of its {sampler.name!r} "
              "sampler (written before it was saved); the run resumes on fresh tracks with a "
              "fresh sampler, so it will not match an uninterrupted run", file=sys.stderr)
    venv = VecMonitor(LockstepVecEnv(
        [lambda: make_env(config, sampler) for _ in range(config.train.n_envs)]
    ))
    exact = False
    if resuming:
        model = PPO.load(run.checkpoint_model, env=venv, device=config.train.device)
        exact = run.replay is not None and restore_rollout(model, venv, run.replay)
        if not exact:
            if run.replay is not None:
                print(f"warning: {run_dir}: the replayed envs do not match the checkpoint; "
                      "resuming on fresh tracks", file=sys.stderr)
            model._last_obs = None  # learn() resets the envs
            model.set_random_seed(seed + 7919 * run.resumed)
        if run.progress:
            what = "forked from a shared prefix" if run.forked else "resuming"
            print(f"{run_dir}: {what} at episode {run.episodes_logged}, "
                  f"timestep {model.num_timesteps}" + ("" if exact else " (fresh tracks)"))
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
    # their own per training seed; after an inexact resume fresh ones, so that it does not
    # repeat its tracks. An exact resume replayed its envs and resets none.
    if not exact:
        venv.seed(track_seed_base(seed, run.resumed, config.train.n_envs))
    return model, venv


def _learn(run: _Run, model, resolved: dict, extra: list) -> None:
    """PPO's learning to the run's budget with the run's callbacks (episode log, validation,
    checkpoints), the sampler's and the user's, then a last validation unless the last
    periodic one is recent."""
    from bocurriculum.training.callbacks import RunInfo, bind, load_callbacks

    config = run.cfg
    run.open_logs()
    run._t0 = time.perf_counter()
    extra = [*load_callbacks(config.train.callbacks), *extra]  # each run its own instances
    bind(extra, RunInfo(run_dir=str(run.dir), scheme=run.scheme, seed=resolved["seed"],
                        curriculum=resolved["curriculum"], config=resolved["study"],
                        start_timestep=int(model.num_timesteps)))
    # the run's own, the sampler's (PLR's scores come from PPO's rollouts), the user's
    hooks = [*(cls(run) for cls in _callback_classes()), *run.sampler.callbacks(), *extra]
    with unchecked_distributions():  # same values, less time per policy call
        model.learn(
            total_timesteps=max(config.total_timesteps - model.num_timesteps, 0),
            callback=hooks, reset_num_timesteps=False, tb_log_name="ppo",
        )
        # A last validation unless the last periodic one is recent (it would nearly repeat).
        last = run.evaluations[-1]["episode"] if run.evaluations else -10**9
        if run.episodes_logged - last >= max(1, config.train.eval_every // 2):
            run.validate(model, model.num_timesteps)


def _finish(run: _Run, model, lr: float, seed: int, fp: dict) -> TrainResult:
    """The final model, the stage switches and ``summary.json`` (written last: the run is
    finished when it exists)."""
    run_dir = run.dir
    run._save_model(model, run_dir / "model_final.zip")
    if not (run_dir / "model_best.zip").exists():  # pragma: no cover - validate() writes it
        run._save_model(model, run_dir / "model_best.zip")
    write_json_atomic(run_dir / "switches.json", [asdict(s) for s in run.schedule.switches])
    result = TrainResult(
        run_dir=str(run_dir), scheme=run.scheme, curriculum=run.curriculum.to_dict(),
        learning_rate=lr, seed=seed, timesteps=int(model.num_timesteps),
        episodes=run.episodes_logged,
        wall_seconds=round(run.elapsed + time.perf_counter() - run._t0, 2),
        final_model=str(run_dir / "model_final.zip"), best_model=str(run_dir / "model_best.zip"),
        best_validation=float(run.best_validation), evaluations=run.evaluations,
        switches=[asdict(s) for s in run.schedule.switches], resumed=run.resumed,
        fingerprint=fp, forked_episodes=_forked_episodes(run_dir),
    )
    write_json_atomic(run_dir / "summary.json", asdict(result))
    return result
