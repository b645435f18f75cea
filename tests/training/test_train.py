import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from bocurriculum.config import load_config
from bocurriculum.errors import ResumeError
from bocurriculum.families import get_setting
from bocurriculum.training import TrainResult, expected_clipped, train

CFG = load_config("smoke")


def read(path):
    with open(path) as f:
        return list(csv.DictReader(f))

CUR = get_setting("both").manual_curriculum(CFG.train.episodes)
ARTEFACTS = ["config.json", "curriculum.json", "episodes.csv", "evaluations.csv", "switches.json",
             "model_best.zip", "model_final.zip", "summary.json", "checkpoint/state.json"]
SEED = 5  # the shared run's


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """One finished smoke run (manual scheme, seed 5), trained once for the module: the tests
    that read a finished run read it, the ones that rerun a finished run rerun a copy of it
    (``finished_copy``), and the determinism test trains its twin."""
    run = tmp_path_factory.mktemp("finished") / "run"
    return run, train(CFG, CUR, run, scheme="manual", seed=SEED, progress=False)


@pytest.fixture
def finished_copy(finished, tmp_path):
    return shutil.copytree(finished[0], tmp_path / "run")


def test_smoke_training_writes_every_artefact(finished):
    run, res = finished
    for name in ARTEFACTS:
        assert (run / name).exists(), name
    state = json.loads((run / "checkpoint" / "state.json").read_text())
    # Exactly the checkpoint's model and best model are kept, named by their timestep.
    assert sorted(p.name for p in (run / "checkpoint").glob("*.zip")) == sorted(
        [state["model"], state["best"]])
    assert any((run / "tb").rglob("events.out.tfevents*"))
    eps = read(run / "episodes.csv")
    assert [int(r["episode"]) for r in eps] == list(range(len(eps)))
    assert len(eps) == res.episodes >= 12
    # Each episode ran on the psi of the stage that was in force when it started.
    assert {int(r["stage"]) for r in eps} == {0, 1, 2, 3}
    for row in eps:
        psi = CUR.stages[int(row["stage"])].params
        assert (float(row["turn_rate"]), float(row["obstacle_prob"])) == (
            psi["turn_rate"], psi["obstacle_prob"])
    assert [s["episode"] for s in res.switches][1:] == CUR.changepoints
    evals = read(run / "evaluations.csv")
    assert len(evals) == len(res.evaluations) >= 3
    assert res.best_validation == pytest.approx(max(float(e["return_mean"]) for e in evals))
    assert TrainResult.load(run) == res


def test_rerun_of_a_finished_run_does_nothing(finished_copy, capsys):
    mtime = os.path.getmtime(finished_copy / "model_final.zip")
    res = train(CFG, CUR, finished_copy, scheme="manual", seed=SEED, progress=True)
    assert "already finished" in capsys.readouterr().out
    assert os.path.getmtime(finished_copy / "model_final.zip") == mtime
    assert res.episodes >= 12


def test_other_config_in_the_same_dir_is_refused(finished_copy):
    with pytest.raises(ResumeError, match="different configuration"):
        train(CFG, CUR, finished_copy, scheme="manual", seed=SEED, learning_rate=1e-3,
              progress=False)


SCRIPT = """
import sys
from bocurriculum.config import load_config
from bocurriculum.families import get_setting
from bocurriculum.training import train
cfg = load_config("smoke", overrides={"train": {"episodes": 40}})
train(cfg, get_setting("both").manual_curriculum(40), sys.argv[1], scheme="manual",
      progress=False)
"""


def _kill_after_checkpoint(run, min_episodes: int) -> dict:
    """Train SCRIPT's run in a subprocess, SIGKILL it once its checkpoint holds
    ``min_episodes`` episodes; returns that checkpoint's state."""
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT, str(run)])
    deadline = time.time() + 120
    state = run / "checkpoint" / "state.json"
    while time.time() < deadline:
        if state.exists() and json.loads(state.read_text())["episodes_logged"] >= min_episodes:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (run / "summary.json").exists(), "the run finished before it was killed"
    return json.loads(state.read_text())


@pytest.mark.slow
def test_a_run_killed_mid_training_resumes_to_the_uninterrupted_result(tmp_path):
    """SIGKILL after a checkpoint (envs mid-episode, episodes logged after it), resume: the
    episode log, validations and final weights equal an uninterrupted run's bit for bit."""
    cfg = load_config("smoke", overrides={"train": {"episodes": 40}})
    cur = get_setting("both").manual_curriculum(40)
    saved = _kill_after_checkpoint(tmp_path / "run", 8)
    res = train(cfg, cur, tmp_path / "run", scheme="manual", progress=False)
    assert res.resumed == 1
    ref = train(cfg, cur, tmp_path / "ref", scheme="manual", progress=False)
    eps = read(tmp_path / "run" / "episodes.csv")
    # Rows are contiguous: those logged after the checkpoint were dropped and redone.
    assert [int(r["episode"]) for r in eps] == list(range(len(eps)))
    assert res.evaluations[: len(saved["evaluations"])] == saved["evaluations"]
    assert eps == read(tmp_path / "ref" / "episodes.csv")
    assert res.evaluations == ref.evaluations
    pa, pb = _params(tmp_path / "run" / "model_final.zip"), _params(tmp_path / "ref" / "model_final.zip")
    assert all(np.array_equal(pa[k], pb[k]) for k in pa)


@pytest.mark.slow
def test_a_checkpoint_without_its_replay_state_resumes_on_fresh_tracks(tmp_path, capsys):
    """A lost replay file (or a checkpoint from before replay states) still resumes, with a
    warning, on other tracks: contiguous logs, the full budget."""
    cfg = load_config("smoke", overrides={"train": {"episodes": 40}})
    run = tmp_path / "run"
    _kill_after_checkpoint(run, 8)
    for f in (run / "checkpoint").glob("replay-*.pkl"):
        f.write_bytes(b"cut off")
    res = train(cfg, get_setting("both").manual_curriculum(40), run, scheme="manual",
                progress=False)
    assert "resumes on fresh tracks" in capsys.readouterr().err
    eps = read(run / "episodes.csv")
    assert res.resumed == 1 and res.episodes == len(eps) >= 40
    assert [int(r["episode"]) for r in eps] == list(range(len(eps)))


def test_expected_clipped_action_matches_monte_carlo():
    rng = np.random.default_rng(0)
    mu = np.array([-1.5, 0.2, 0.9, 3.0])
    sigma = np.array([0.5, 1.0, 0.3, 2.0])
    x = np.clip(mu + sigma * rng.standard_normal((400_000, 4)), 0.0, 1.0)
    assert expected_clipped(mu, sigma, 0.0, 1.0) == pytest.approx(x.mean(0), abs=3e-3)


def test_pixel_observations_train_the_cnn_policy(tmp_path):
    from stable_baselines3 import PPO
    from stable_baselines3.common.policies import ActorCriticCnnPolicy

    cfg = CFG.replace(env={"obs_type": "pixels"}, train={"episodes": 4, "eval_every": 4,
                                                         "eval_episodes": 1})
    res = train(cfg, get_setting("both").manual_curriculum(4), tmp_path / "run", progress=False)
    model = PPO.load(res.final_model, device="cpu")
    assert isinstance(model.policy, ActorCriticCnnPolicy)
    assert model.observation_space.shape == (3, 96, 96)  # SB3 transposes the 96x96x3 frames


def _params(path):
    from stable_baselines3 import PPO

    model = PPO.load(path, device="cpu")
    return {k: v.detach().numpy().copy() for k, v in model.policy.state_dict().items()}


def test_training_is_deterministic_for_a_fixed_seed(finished, tmp_path):
    """The same config and seed give the same episodes, validations and weights; another seed
    gives other ones (so the check can fail). Run a is the module's shared run, trained
    earlier in this process: b, trained now, must not depend on what ran in between."""
    runs = {"a": finished[0], "b": tmp_path / "b", "c": tmp_path / "c"}
    a = finished[1]
    b = train(CFG, CUR, runs["b"], scheme="manual", seed=SEED, progress=False)
    train(CFG, CUR, runs["c"], scheme="manual", seed=SEED + 1, progress=False)
    strip = ("run_dir", "wall_seconds", "final_model", "best_model")
    cols = ("episode", "timestep", "stage", "return", "length", "tiles_visited", "collisions")

    def table(run):
        return [tuple(r[k] for k in cols) for r in read(runs[run] / "episodes.csv")]

    assert table("a") == table("b")
    assert {k: v for k, v in vars(a).items() if k not in strip} == \
        {k: v for k, v in vars(b).items() if k not in strip}
    pa, pb, pc = (_params(runs[r] / "model_final.zip") for r in "abc")
    assert all(np.array_equal(pa[k], pb[k]) for k in pa)
    assert table("a") != table("c")
    assert not all(np.array_equal(pa[k], pc[k]) for k in pa)


def test_track_seeds_never_repeat_across_resumes_and_stay_below_evaluation_seeds():
    from bocurriculum.evaluation.sets import TEST_SEED_BASE
    from bocurriculum.training.run import track_seed_base

    n_envs = 4
    assert track_seed_base(3, 0, n_envs) == 30_000  # a first run keeps its tracks
    bases = [track_seed_base(3, r, n_envs) for r in range(200)]
    assert len(set(bases)) == len(bases)  # the old `resumed % 10` repeated after 10
    for seed in (0, 99):
        for r in range(50):
            b = track_seed_base(seed, r, n_envs)
            assert 0 <= b and b + n_envs <= TEST_SEED_BASE


def test_the_lockstep_vec_env_trains_exactly_as_sb3_s_dummy_vec_env(finished, tmp_path,
                                                                   monkeypatch):
    """LockstepVecEnv only drops DummyVecEnv's deep copy of the infos: same episodes, same
    weights. The lockstep run is the module's shared run (trained on LockstepVecEnv)."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from bocurriculum.training import vec_env

    lockstep, a = finished
    monkeypatch.setattr(vec_env, "LockstepVecEnv", DummyVecEnv)
    b = train(CFG, CUR, tmp_path / "dummy", scheme="manual", seed=SEED, progress=False)
    assert read(lockstep / "episodes.csv") == read(tmp_path / "dummy" / "episodes.csv")
    assert a.evaluations == b.evaluations
    pa, pb = _params(lockstep / "model_final.zip"), _params(tmp_path / "dummy" / "model_final.zip")
    assert all(np.array_equal(pa[k], pb[k]) for k in pa)


def test_non_finite_policy_weights_stop_the_run_before_any_checkpoint(tmp_path):
    """torch.distributions' own checks are off during training (unchecked_distributions), so
    the run's callback checks the weights before each rollout, before it may checkpoint."""
    import types

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from bocurriculum.curriculum import CurriculumSchedule
    from bocurriculum.study.schemes import default_curriculum
    from bocurriculum.training.run import _callback_classes, make_env
    from bocurriculum.training.vec_env import LockstepVecEnv

    cfg = load_config("smoke")
    venv = VecMonitor(LockstepVecEnv(
        [lambda: make_env(cfg, CurriculumSchedule(default_curriculum(cfg)))]))
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=8, policy_kwargs={"net_arch": [4]},
                device="cpu")
    checkpoints = _callback_classes()[2]  # the checkpoint callback checks the weights
    callback = checkpoints(types.SimpleNamespace(dir=tmp_path))  # the run it reports
    callback.init_callback(model)
    callback.on_rollout_start()  # finite weights: nothing happens
    with torch.no_grad():
        next(model.policy.parameters()).view(-1)[0] = float("nan")
    with pytest.raises(FloatingPointError, match="no longer finite"):
        callback.on_rollout_start()
    venv.close()
