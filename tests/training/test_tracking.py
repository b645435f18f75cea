"""User callbacks in training runs (bocurriculum.training.callbacks) and the W&B and MLflow
trackers (bocurriculum.training.tracking), with the real libraries, offline."""

import csv
import json
from dataclasses import replace
from pathlib import Path

import callback_probe  # a module of this directory, importable by reference
import pytest

from bocurriculum.config import load_config
from bocurriculum.errors import ConfigError
from bocurriculum.families import get_setting
from bocurriculum.training import train
from bocurriculum.training.callbacks import RunInfo, callback_spec, load_callbacks

CFG = load_config("smoke")
CUR = get_setting("both").manual_curriculum(CFG.train.episodes)


def _episodes(run_dir):
    with open(Path(run_dir) / "episodes.csv") as f:
        return list(csv.DictReader(f))


def test_each_run_makes_its_own_instance_of_each_configured_callback(tmp_path):
    cfg = replace(CFG, train=replace(CFG.train, callbacks=("callback_probe:SeenEpisodes",)))
    for seed in (0, 1):
        train(cfg, CUR, tmp_path / f"seed_{seed}", scheme="manual", seed=seed, progress=False)
    seen = [json.loads((tmp_path / f"seed_{s}" / callback_probe.SEEN).read_text())
            for s in (0, 1)]
    for s, got in zip((0, 1), seen, strict=True):
        assert got["episodes"] == len(_episodes(tmp_path / f"seed_{s}"))  # every episode
        assert got["run"] == {"scheme": "manual", "seed": s, "start": 0,
                              "dir": str(tmp_path / f"seed_{s}")}
        assert got["curriculum"] == CUR.to_dict()["stages"]
    assert seen[0]["instance"] != seen[1]["instance"]  # one instance per run


def test_callbacks_are_not_part_of_a_runs_identity(tmp_path):
    train(CFG, CUR, tmp_path / "run", progress=False)
    cfg = replace(CFG, train=replace(CFG.train, callbacks=("callback_probe:SeenEpisodes",)))
    train(cfg, CUR, tmp_path / "run", progress=False)  # the same run: nothing to train
    assert not (tmp_path / "run" / callback_probe.SEEN).exists()
    assert cfg.identity() == CFG.identity()


def test_bad_callback_references_fail_in_one_line_naming_the_entry(tmp_path):
    with pytest.raises(ConfigError, match=r"train.callbacks\[0\] must be 'package.module:Class'"):
        load_config("smoke", overrides={"train": {"callbacks": ["no_colon"]}})
    for spec, message in [
        ("callback_probe:Missing", r"train.callbacks\[0\] = .*has no attribute 'Missing'"),
        ("no_such_module_q:X", "cannot import module 'no_such_module_q'"),
        ("callback_probe:NOT_A_CALLBACK", "not a Stable-Baselines3 callback class"),
        ("callback_probe:NeedsArguments", "making one with no arguments failed"),
    ]:
        with pytest.raises(ConfigError, match=message):
            load_callbacks([spec])


def test_a_class_becomes_a_reference_workers_can_load():
    assert callback_spec(callback_probe.SeenEpisodes) == "callback_probe:SeenEpisodes"
    assert callback_spec("a.b:C") == "a.b:C"
    with pytest.raises(ConfigError, match="pass the callback's class, not an instance"):
        callback_spec(callback_probe.SeenEpisodes())

    def local():
        class Inner(callback_probe.SeenEpisodes):
            pass
        return Inner
    with pytest.raises(ConfigError, match="defined inside a function"):
        callback_spec(local())
    assert [type(c).__name__ for c in load_callbacks([callback_spec(
        callback_probe.SeenEpisodes)])] == ["SeenEpisodes"]


def test_a_reference_to_a_file_loads_its_class(tmp_path):
    path = Path(callback_probe.__file__)
    (cb,) = load_callbacks([f"{path}:SeenEpisodes"])
    assert type(cb).__name__ == "SeenEpisodes"


def test_run_info_names_a_run_by_its_last_two_directories():
    assert RunInfo("/x/study/runs/default/seed_03", "default", 3).name == "default/seed_03"


# ----------------------------------------------------------------------------- trackers
def test_mlflow_gets_every_episode_and_sb3_value_in_an_sqlite_store(tmp_path, monkeypatch):
    pytest.importorskip("mlflow")
    from mlflow import MlflowClient

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    monkeypatch.setenv("MLFLOW_EXPERIMENT_NAME", "smoke")
    from bocurriculum.training.tracking import MLflowCallback

    run_dir = tmp_path / "study" / "runs" / "manual" / "seed_00"
    train(CFG, CUR, run_dir, scheme="manual", progress=False, callbacks=[MLflowCallback()])
    client = MlflowClient(uri)
    (run,) = client.search_runs([client.get_experiment_by_name("smoke").experiment_id])
    assert run.info.run_name == "manual/seed_00" and run.info.status == "FINISHED"
    assert run.data.tags["bocurriculum.study"] == "study"
    assert run.data.params["scheme"] == "manual" and run.data.params["seed"] == "0"
    assert run.data.params["study.ppo.n_steps"] == str(CFG.ppo.n_steps)
    rows = _episodes(run_dir)
    history = client.get_metric_history(run.info.run_id, "episode/return")
    assert [h.value for h in sorted(history, key=lambda h: h.step)] == pytest.approx(
        [float(r["return"]) for r in rows], abs=1e-4)  # episodes.csv keeps 4 decimals
    assert sorted(h.step for h in history) == [int(r["timestep"]) for r in rows]
    tiles = client.get_metric_history(run.info.run_id, "episode/tiles_visited")
    assert sorted(m.value for m in tiles) == sorted(float(r["tiles_visited"]) for r in rows)
    for key in ("train/loss", "validation/return_mean", "time/fps"):
        assert client.get_metric_history(run.info.run_id, key), key  # SB3's dumps


def test_wandb_offline_writes_a_run_with_the_episodes(tmp_path, monkeypatch):
    pytest.importorskip("wandb")
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_DIR", str(tmp_path))
    monkeypatch.setenv("WANDB_SILENT", "true")
    from bocurriculum.training.tracking import WandbCallback

    run_dir = tmp_path / "study" / "runs" / "default" / "seed_01"
    train(CFG, CUR, run_dir, scheme="default", seed=1, progress=False,
          callbacks=[WandbCallback()])
    (record,) = (tmp_path / "wandb").glob("offline-run-*/run-*.wandb")
    data = record.read_bytes()  # W&B's own record format: the names are in it verbatim
    for key in (b"episode/return", b"episode/tiles_visited", b"train/loss",
                b"default/seed_01", b"bocurriculum"):
        assert key in data, key


def test_a_tracker_that_breaks_mid_run_warns_once_and_the_run_finishes(tmp_path, capsys):
    (cb,) = load_callbacks(["callback_probe:BreaksOnSecondLog"])
    res = train(CFG, CUR, tmp_path / "run", progress=False, callbacks=[cb])
    assert res.episodes == len(_episodes(tmp_path / "run")) >= CFG.train.episodes
    err = capsys.readouterr().err
    assert err.count("BreaksOnSecondLog stopped logging (RuntimeError: tracker down)") == 1
    assert cb.calls == 2  # nothing more was sent after it broke
