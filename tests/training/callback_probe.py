"""Callbacks the tests hand to training runs by reference (``callback_probe:SeenEpisodes``):
a module of its own, so that worker processes import it as the package would a user's."""

import json
import uuid
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from bocurriculum.training.tracking import TrackingCallback

SEEN = "callback_seen.json"
NOT_A_CALLBACK = 3


class SeenEpisodes(BaseCallback):
    """Counts the episodes it saw and, at the end, writes them with the run it was bound to
    into ``RUN_DIR/callback_seen.json``."""

    def __init__(self):
        super().__init__()
        self.instance = uuid.uuid4().hex
        self.episodes = 0
        self.run = None

    def set_run(self, run):
        self.run = run

    def _on_step(self) -> bool:
        self.episodes += int(np.sum(self.locals["dones"]))
        return True

    def _on_training_end(self) -> None:
        run = self.run
        Path(run.run_dir, SEEN).write_text(json.dumps({
            "episodes": self.episodes, "instance": self.instance,
            "run": {"scheme": run.scheme, "seed": run.seed, "start": run.start_timestep,
                    "dir": run.run_dir},
            "curriculum": run.curriculum["stages"]}))


class NeedsArguments(BaseCallback):
    def __init__(self, project):
        super().__init__()


class BreaksOnSecondLog(TrackingCallback):
    """A tracker whose service goes down after its first message."""

    def open(self, run):
        self.calls = 0

    def log(self, values, step):
        self.calls += 1
        if self.calls == 2:
            raise RuntimeError("tracker down")

    def close(self):
        pass
