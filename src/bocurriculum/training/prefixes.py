"""Shared training prefixes: a run forks from another run's checkpoint where the two would
train identically.

Two runs of the same seed and the same configuration (the config identity, the learning
rate) train bit for bit alike for as long as every episode they have *started* ran in the
same stage: PPO-Default's run of seed ``s`` and a curriculum whose first stage is the default
environment are one run until that curriculum's first changepoint. The package's checkpoints
resume exactly (random generators, episodes in progress, the schedule's counters), so a run
can start from such a checkpoint of another run instead of from scratch, and its episodes,
validations and weights equal those it would have trained itself (``tests/training/
test_prefixes.py`` compares their digests).

The store (``STUDY/prefixes/KEY/``, :attr:`bocurriculum.artefacts.StudyLayout.prefixes`, with
``KEY`` the digest of the seed, the configuration identity, the learning rate and the first
stage's parameters) holds, per key, one entry per checkpoint a run took while every episode it
had started was in its first stage: ``ep-EEEEEE/`` with the checkpoint's files, its episode
and validation logs and ``state.json``. An entry is written once (a second run with the same
prefix has the same files) into a temporary directory and renamed, so a kill leaves none
half-written. Disk use is bounded: at most ``train.episodes / train.checkpoint_every`` entries
per seed and first stage (one per checkpoint of the run that stays longest in it), each a
model, its best model and a replay record; deleting ``STUDY/prefixes`` is always safe (runs
then train from the start).

A run forks from the entry with the highest episode count below its own first changepoint
(the schedule picks an episode's stage by the count of finished episodes when it begins, so
every episode such an entry had begun, those in progress included, is a first-stage episode
of the forking run as well). Only ``sequence`` curricula in episodes share (per-episode samplings draw
their stages from the start). Whether a run forked changes its compute, never its numbers:
the same config gives the same answer with ``train.share_prefixes`` on or off, for any order
in which runs finish (a store visible to some workers only, as on a multi-node cluster,
just saves less).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from bocurriculum.artefacts import StudyLayout
from bocurriculum.curriculum import Curriculum
from bocurriculum.utils import write_json_atomic

LOGS = ("episodes.csv", "evaluations.csv", "switches.json")


def first_stage_episodes(curriculum: Curriculum) -> float | None:
    """Episodes a run spends in its first stage (infinite for one stage); None for a
    curriculum that cannot share a prefix (per-episode sampling, or timestep units)."""
    if not curriculum.is_sequence or curriculum.unit != "episodes":
        return None
    cps = curriculum.changepoints
    return float(cps[0]) if cps else math.inf


def prefix_key(identity: dict, learning_rate: float, seed: int, curriculum: Curriculum
               ) -> str | None:
    """The digest that two runs sharing a prefix have in common, or None (see
    :func:`first_stage_episodes`)."""
    if first_stage_episodes(curriculum) is None:
        return None
    data = {"study": identity, "learning_rate": float(learning_rate), "seed": int(seed),
            "first_stage": dict(curriculum.stages[0].params), "unit": curriculum.unit}
    text = json.dumps(data, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _copy_files(state: dict[str, Any], from_ck: Path, from_logs: Path, to_ck: Path,
                to_logs: Path) -> None:
    """Copy a checkpoint's files (the model, replay and best model ``state`` names) and the
    run's logs, those that exist."""
    for names, src, dst in (((state["model"], state["replay"], state["best"]), from_ck, to_ck),
                            (LOGS, from_logs, to_logs)):
        for name in names:
            if (src / name).exists():
                shutil.copyfile(src / name, dst / name)


class PrefixStore:
    """The entries of one prefix key (see the module docstring)."""

    def __init__(self, root: str | Path, key: str, first_stage: float):
        self.dir = Path(root) / key
        self.key = key
        self.first_stage = first_stage

    @classmethod
    def for_run(cls, root: str | Path | None, identity: dict, learning_rate: float, seed: int,
                curriculum: Curriculum) -> PrefixStore | None:
        """The store of a run, or None where it cannot share (no store, or its curriculum)."""
        key = prefix_key(identity, learning_rate, seed, curriculum)
        if root is None or key is None:
            return None
        return cls(root, key, first_stage_episodes(curriculum) or 0.0)

    def publish(self, run_dir: Path, state: dict[str, Any], started: int) -> None:
        """Copy the checkpoint ``state`` of ``run_dir`` (just written) as the entry of the
        schedule's episode count ``started`` (the episodes finished at the checkpoint: every
        episode begun before it, those in progress included, began at a count of at most
        this, and a stage is chosen by that count), if all of them were in the first stage
        (``started < first_stage``) and the entry is not there yet."""
        if started >= self.first_stage:
            return
        entry = self.dir / f"ep-{started:06d}"
        if entry.exists():
            return
        self.dir.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".tmp-", dir=self.dir))
        try:
            _copy_files(state, run_dir / "checkpoint", run_dir, tmp, tmp)
            (tmp / "state.json").write_text(json.dumps({**state, "started": started}))
            os.replace(tmp, entry)  # atomic: the entry is whole or absent
        except OSError:
            shutil.rmtree(tmp, ignore_errors=True)  # another run published it first

    def best_entry(self) -> Path | None:
        """The entry with the highest episode count below this run's first changepoint (so
        every episode the entry had begun is a first-stage episode of this run too)."""
        if not self.dir.is_dir():
            return None
        best, most = None, -1
        for entry in self.dir.glob("ep-*"):
            try:
                started = int(entry.name[3:])
            except ValueError:
                continue
            if most < started < self.first_stage and (entry / "state.json").exists():
                best, most = entry, started
        return best

    def fork_into(self, run_dir: Path) -> dict | None:
        """Start ``run_dir`` (no checkpoint of its own) from the best entry: its checkpoint
        files and logs are copied in, and its ``state.json`` marked as a fork. Returns what
        was forked (``key``, ``episodes``, ``timesteps``), or None without an entry."""
        entry = self.best_entry()
        if entry is None:
            return None
        state = json.loads((entry / "state.json").read_text())
        ck = run_dir / "checkpoint"
        ck.mkdir(parents=True, exist_ok=True)
        _copy_files(state, entry, entry, ck, run_dir)
        forked = {"key": self.key, "episodes": int(state["episodes_logged"]),
                  "timesteps": int(state["num_timesteps"]), "started": int(state["started"])}
        state = {k: v for k, v in state.items() if k != "started"}
        write_json_atomic(ck / "state.json", {**state, "fork": forked})  # last: the fork is whole
        return forked


def saving(root: str | Path) -> tuple[int, int, int]:
    """``(runs, episodes held, episodes forked)`` over the finished training runs of a study
    directory (``runs/*/seed_*`` and ``search/trials/*/seed_*``) that were trained by a
    version that shares prefixes: the runs' logged episodes, and how many of them came from
    another run's checkpoint (runs from before report no saving, and are not counted)."""
    runs = held = forked = 0
    for path in StudyLayout(root).run_summaries():
        try:
            data = json.loads(path.read_text())
            if "forked_episodes" not in data:
                continue
            held += int(data["episodes"])
            forked += int(data["forked_episodes"] or 0)
            runs += 1
        except (OSError, ValueError, KeyError, TypeError):
            continue
    return runs, held, forked
