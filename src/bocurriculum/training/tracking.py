"""Send a study's training runs to the tracker you already use: Weights & Biases or MLflow.

Each is a Stable-Baselines3 callback made with no arguments, so a study can hand it to every
run by reference (:mod:`bocurriculum.training.callbacks`)::

    [train]
    callbacks = ["bocurriculum.training.tracking:MLflowCallback"]

or ``run_study(cfg, out, callbacks=[WandbCallback])``. One tracked run per training run,
named by the run's directory (``default/seed_03``, ``trial_004/seed_01``) and grouped by the
study directory's name, with the scheme, seed, curriculum and config as its parameters. It
logs every finished episode (``episode/return``, ``episode/length``, ``episode/stage`` and
the family's numeric episode metrics, at the episode's timestep) and every value
Stable-Baselines3 logs (``train/loss``, ``rollout/ep_rew_mean``, ``validation/return_mean``
...). Settings come from each library's own environment variables, which every worker
process inherits:

- W&B: ``WANDB_PROJECT`` (default ``bocurriculum``), ``WANDB_ENTITY``, ``WANDB_MODE``
  (``offline`` writes ``./wandb/offline-run-*`` for a later ``wandb sync``), ``WANDB_DIR``.
  A resumed run continues its W&B run (its id is derived from the run directory).
- MLflow: ``MLFLOW_TRACKING_URI`` (a server, or ``sqlite:///mlflow.db``),
  ``MLFLOW_EXPERIMENT_NAME`` (default ``bocurriculum``). A resumed run continues its MLflow
  run (found by its ``bocurriculum.run_dir`` tag).

A tracker that fails to log mid-run prints one warning and stops logging; the training run
goes on (its own files are the record). One that cannot start fails the run, which the study
retries and reports like any failed run. Install the extras with
``pip install "bocurriculum[wandb]"`` or ``"bocurriculum[mlflow]"``.
"""

from __future__ import annotations

import hashlib
import json
import math
import numbers
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import KVWriter

from bocurriculum.training.callbacks import RunInfo


def _numeric(values: dict[str, Any]) -> dict[str, float]:
    """The finite real numbers of ``values`` (SB3 also logs strings and videos)."""
    out = {}
    for key, value in values.items():
        if isinstance(value, np.ndarray) and value.size == 1:
            value = value.item()
        if isinstance(value, numbers.Real) and not isinstance(value, bool) \
                and math.isfinite(float(value)):
            out[key] = float(value)
    return out


class _Forward(KVWriter):
    """Stable-Baselines3's logger output that hands each dump to a tracker."""

    def __init__(self, tracker: TrackingCallback):
        self.tracker = tracker

    def write(self, key_values: dict[str, Any], key_excluded: dict, step: int = 0) -> None:
        self.tracker._send(_numeric(key_values), step)

    def close(self) -> None:
        pass


class TrackingCallback(BaseCallback):
    """The common part of the trackers: one tracked run per training run, every finished
    episode and every value Stable-Baselines3 logs. A tracker of your own subclasses it and
    defines ``open(run)``, ``log(values, step)`` and ``close()``."""

    def __init__(self) -> None:
        super().__init__()
        self.run_info: RunInfo | None = None
        self._writer: _Forward | None = None
        self._metrics: tuple[str, ...] = ()
        self._broken = False

    # ------------------------------------------------------------- the tracker's part
    def open(self, run: RunInfo) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def log(self, values: dict[str, float], step: int) -> None:  # pragma: no cover
        raise NotImplementedError

    def close(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    # ----------------------------------------------------------------- the callback
    def set_run(self, run: RunInfo) -> None:
        self.run_info = run

    def _on_training_start(self) -> None:
        run = self.run_info or RunInfo(run_dir=str(Path.cwd() / "run"), scheme="run", seed=0,
                                       start_timestep=int(self.num_timesteps))
        from bocurriculum.families import get_family

        family = get_family((run.config.get("env") or {}).get("family"))
        self._metrics = tuple(m.name for m in family.metrics if m.derive is None)
        self.open(run)
        self._writer = _Forward(self)
        self.model.logger.output_formats.append(self._writer)

    def _on_step(self) -> bool:
        for k in np.flatnonzero(self.locals["dones"]):
            info = self.locals["infos"][k]
            episode = info.get("episode")
            if not episode:
                continue
            values = {"episode/return": episode["r"], "episode/length": episode["l"],
                      "episode/stage": info.get("stage"),
                      **{f"episode/{m}": info.get(m) for m in self._metrics}}
            self._send(_numeric(values), self.num_timesteps)
        return True

    def _on_training_end(self) -> None:
        if self._writer is not None and self._writer in self.model.logger.output_formats:
            self.model.logger.output_formats.remove(self._writer)
        if not self._broken:
            try:
                self.close()
            except Exception as err:  # noqa: BLE001 - the run's own files are the record
                self._warn(err)

    def _send(self, values: dict[str, float], step: int) -> None:
        if self._broken or not values:
            return
        try:
            self.log(values, int(step))
        except Exception as err:  # noqa: BLE001 - the run goes on without its tracker
            self._broken = True
            self._warn(err)

    def _warn(self, err: BaseException) -> None:
        where = self.run_info.run_dir if self.run_info else "a training run"
        print(f"warning: {where}: {type(self).__name__} stopped logging "
              f"({type(err).__name__}: {err}); the run goes on, its files are complete",
              file=sys.stderr)


def _group(run: RunInfo) -> str:
    """The study a run belongs to: its directory's name (``runs/STUDY/...``)."""
    parts = Path(run.run_dir).resolve().parts
    for marker in ("runs", "search"):
        if marker in parts:
            i = len(parts) - 1 - parts[::-1].index(marker)
            if i > 0:
                return parts[i - 1]
    return Path(run.run_dir).resolve().parent.parent.name


def _params(run: RunInfo) -> dict[str, Any]:
    return {"scheme": run.scheme, "seed": run.seed, "run_dir": run.run_dir,
            "curriculum": run.curriculum, "study": run.config}


def _flat(values: dict[str, Any], prefix: str = "") -> dict[str, str]:
    """Nested dicts as dotted keys (``study.ppo.n_steps``), lists as JSON: MLflow's params."""
    out = {}
    for key, value in values.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and name != "curriculum":
            out.update(_flat(value, f"{name}."))
        else:
            out[name] = (json.dumps(value, sort_keys=True) if isinstance(value, (dict, list))
                         else str(value))
    return out


class WandbCallback(TrackingCallback):
    """Weights & Biases: one W&B run per training run (module docstring)."""

    def open(self, run: RunInfo) -> None:
        import wandb

        run_id = hashlib.sha1(str(Path(run.run_dir).resolve()).encode()).hexdigest()[:16]
        self._run = wandb.init(
            project=os.environ.get("WANDB_PROJECT", "bocurriculum"), group=_group(run),
            name=run.name, id=run_id, resume="allow", config=_params(run),
            job_type=run.scheme, reinit="create_new")

    def log(self, values: dict[str, float], step: int) -> None:
        self._run.log(values, step=step)

    def close(self) -> None:
        self._run.finish()


class MLflowCallback(TrackingCallback):
    """MLflow: one MLflow run per training run (module docstring)."""

    TAG = "bocurriculum.run_dir"

    def open(self, run: RunInfo) -> None:
        from mlflow import MlflowClient

        self._client = client = MlflowClient()  # MLFLOW_TRACKING_URI, or MLflow's default
        name = os.environ.get("MLFLOW_EXPERIMENT_NAME", "bocurriculum")
        experiment = client.get_experiment_by_name(name)
        if experiment is None:
            try:
                experiment_id = client.create_experiment(name)
            except Exception:  # noqa: BLE001 - another worker created it meanwhile
                experiment_id = client.get_experiment_by_name(name).experiment_id
        else:
            experiment_id = experiment.experiment_id
        key = str(Path(run.run_dir).resolve())
        found = client.search_runs([experiment_id], filter_string=f"tags.`{self.TAG}` = "
                                   f"'{key}'", max_results=1)
        if found:  # a resumed run continues its MLflow run
            self._run_id = found[0].info.run_id
            client.update_run(self._run_id, status="RUNNING")
        else:
            created = client.create_run(experiment_id, run_name=run.name, tags={
                self.TAG: key, "bocurriculum.study": _group(run),
                "bocurriculum.scheme": run.scheme})
            self._run_id = created.info.run_id
            from mlflow.entities import Param

            params = [Param(k, v) for k, v in _flat(_params(run)).items()]
            for i in range(0, len(params), 100):  # MLflow takes at most 100 per batch
                client.log_batch(self._run_id, params=params[i:i + 100])

    def log(self, values: dict[str, float], step: int) -> None:
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        self._client.log_batch(self._run_id, metrics=[
            Metric(key, value, now, step) for key, value in values.items()])

    def close(self) -> None:
        self._client.set_terminated(self._run_id)
