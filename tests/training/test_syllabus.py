"""Syllabus's automatic curricula (learning progress, PLR) as samplings of a training run."""

import csv
import json
import pickle
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from bocurriculum.config import load_config
from bocurriculum.curriculum import SAMPLERS, Curriculum, sampler_class
from bocurriculum.errors import ConfigError, MissingExtraError
from bocurriculum.families import get_setting
from bocurriculum.training import syllabus as syl
from bocurriculum.training import train

pytest.importorskip("syllabus", reason="the [syllabus] extra is not installed")

CFG = load_config("smoke", overrides={"train": {"n_envs": 4, "episodes": 12}})
STAGES = [dict(s.params) for s in get_setting("both").manual_curriculum(12).stages]
SAMPLINGS = ["learning-progress", "plr"]


def curriculum(sampling, budget=12):
    return Curriculum.drawn(STAGES, budget, sampling)


def read(path):
    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.fixture
def recorder(monkeypatch):
    """Records the run's sampler (a SyllabusCurriculum), every task its curriculum draws (in
    draw order) and every env reset's stage (in reset order)."""
    rec = {"owners": [], "drawn": [], "resets": []}

    def recording(cls):
        class Recording(cls):
            def __init__(self, *args, **kwargs):
                super().__init__(*args, **kwargs)
                rec["owners"].append(self)
                sample = self.unwrapped.sample

                def recorded(k=1):
                    tasks = sample(k)
                    rec["drawn"].extend(tasks)
                    return tasks

                self.unwrapped.sample = recorded  # the thread calls curriculum.sample(k=1)

        return Recording

    reset = syl.SyllabusEnv.reset

    def recorded_reset(self, **kwargs):
        obs, info = reset(self, **kwargs)
        u = self.env.unwrapped
        rec["resets"].append((info["stage"], u.turn_rate, u.obstacle_prob))
        return obs, info

    for sampling in SAMPLINGS:  # the registry builds each run's sampler
        monkeypatch.setitem(SAMPLERS, sampling, recording(SAMPLERS[sampling]))
    monkeypatch.setattr(syl.SyllabusEnv, "reset", recorded_reset)
    return rec


@pytest.mark.parametrize("sampling", SAMPLINGS)
def test_the_curriculum_picks_every_episode_and_all_envs_stay_consistent(
        tmp_path, recorder, sampling):
    res = train(CFG, curriculum(sampling), tmp_path / "run", scheme=sampling, progress=False)
    eps = read(tmp_path / "run" / "episodes.csv")
    assert len(eps) == res.episodes >= 12
    assert {int(r["stage"]) for r in eps} <= set(range(len(STAGES)))
    # Every finished episode ran on the psi of the task it was given.
    for row in eps:
        psi = STAGES[int(row["stage"])]
        assert (float(row["turn_rate"]), float(row["obstacle_prob"])) == (
            psi["turn_rate"], psi["obstacle_prob"])
    # Every reset of every env took the next task the curriculum drew, and set its params.
    resets = recorder["resets"]
    assert len(resets) >= len(eps) + CFG.train.n_envs
    assert [s for s, _, _ in resets] == recorder["drawn"][: len(resets)]
    for stage, turn_rate, obstacle_prob in resets:
        assert (turn_rate, obstacle_prob) == (STAGES[stage]["turn_rate"],
                                              STAGES[stage]["obstacle_prob"])
    # The run's schedule counted the episodes; the first stage is logged as a switch; the
    # checkpoint holds the replay state with the curriculum's own.
    state = json.loads((tmp_path / "run" / "checkpoint" / "state.json").read_text())
    assert state["schedule"]["episodes"] >= state["episodes_logged"]
    replay = pickle.loads((tmp_path / "run" / "checkpoint" / state["replay"]).read_bytes())
    expected = {"_rng"} if sampling == "learning-progress" else {"_np_state", "_task_sampler"}
    assert set(pickle.loads(replay["syllabus"])) >= expected
    assert res.switches[0]["episode"] == 0 and len(res.switches) == 1


def test_learning_progress_learns_from_episode_success(tmp_path, recorder):
    res = train(CFG, curriculum("learning-progress"), tmp_path / "run", progress=False)
    lp = recorder["owners"][0].unwrapped
    assert lp.episode_updates >= res.episodes  # every finished episode reached it
    assert lp.distribution_updates >= 2  # the first at its first draw, then from feedback
    assert lp.task_rates is not None and np.all((lp.task_rates >= 0) & (lp.task_rates <= 1))
    assert lp.task_rates.max() > 0  # fractions of the track driven
    dist = recorder["owners"][0].distribution()
    assert sum(dist) == pytest.approx(1.0)
    assert not np.allclose(dist, 1 / len(STAGES))  # no longer uniform


def test_plr_scores_the_stages_from_ppos_rollouts(tmp_path, recorder):
    train(CFG, curriculum("plr"), tmp_path / "run", progress=False)
    plr = recorder["owners"][0].unwrapped
    sampler = plr._task_sampler
    assert plr.num_updates >= CFG.ppo.n_steps  # one update per rollout step
    assert (sampler.unseen_task_weights == 0).any()  # stages scored
    assert (sampler.task_scores > 0).any()
    dist = recorder["owners"][0].distribution()
    assert sum(dist) == pytest.approx(1.0)
    assert not np.allclose(dist, 1 / len(STAGES))


@pytest.mark.parametrize("sampling", SAMPLINGS)
def test_the_same_seed_gives_the_same_task_sequence(tmp_path, sampling):
    cfg = CFG.replace(train={"eval_every": 100, "checkpoint_every": 100})
    for name in ("a", "b"):
        train(cfg, curriculum(sampling), tmp_path / name, progress=False)
    a, b = read(tmp_path / "a" / "episodes.csv"), read(tmp_path / "b" / "episodes.csv")
    assert a == b


def test_without_the_extra_these_samplings_fail_fast(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "syllabus", None)
    for sampling in SAMPLINGS:
        with pytest.raises(MissingExtraError) as err:
            sampler_class(sampling).check(CFG.family)
        assert syl.INSTALL in str(err.value) and "\n" not in str(err.value)
    for sampling in ("sequence", "uniform", "box"):  # the other samplings need nothing
        sampler_class(sampling).check(CFG.family)
    with pytest.raises(MissingExtraError, match=r"pip install -e \"\.\[syllabus\]\""):
        train(CFG, curriculum("plr"), tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()  # nothing written, nothing trained


SCRIPT = """
import sys
from bocurriculum.config import load_config
from bocurriculum.curriculum import Curriculum
from bocurriculum.families import get_setting
from bocurriculum.training import train
cfg = load_config("smoke", overrides={"train": {"episodes": 40}})
stages = [dict(s.params) for s in get_setting("both").manual_curriculum(40).stages]
train(cfg, Curriculum.drawn(stages, 40, sys.argv[2]), sys.argv[1], progress=False)
"""


@pytest.mark.slow
@pytest.mark.parametrize("sampling", ["learning-progress", "plr"])
def test_a_killed_syllabus_run_resumes_to_the_uninterrupted_result(tmp_path, capsys,
                                                                   sampling):
    """SIGKILL after a checkpoint, resume: the curriculum's state (learning progress's
    averages, PLR's scores, their generators) and the envs' episodes in progress come back,
    so the episodes (and their stages), the validations and the weights equal an
    uninterrupted run's."""
    run = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT, str(run), sampling])
    state = run / "checkpoint" / "state.json"
    deadline = time.time() + 180
    while time.time() < deadline:
        if state.exists() and json.loads(state.read_text())["episodes_logged"] >= 8:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (run / "summary.json").exists(), "the run finished before it was killed"
    saved = json.loads(state.read_text())
    assert saved["replay"], "the checkpoint has no replay state"
    cfg = load_config("smoke", overrides={"train": {"episodes": 40}})
    res = train(cfg, curriculum(sampling, 40), run, progress=False)
    assert "fresh" not in capsys.readouterr().err
    ref = train(cfg, curriculum(sampling, 40), tmp_path / "ref", progress=False)
    eps = read(run / "episodes.csv")
    assert res.resumed == 1
    assert [int(r["episode"]) for r in eps] == list(range(len(eps)))
    assert eps == read(tmp_path / "ref" / "episodes.csv")
    assert len({r["stage"] for r in eps}) > 1  # the curriculum drew several stages
    assert res.evaluations == ref.evaluations
    from stable_baselines3 import PPO

    pa = PPO.load(run / "model_final.zip", device="cpu").policy.state_dict()
    pb = PPO.load(tmp_path / "ref" / "model_final.zip", device="cpu").policy.state_dict()
    assert all(np.array_equal(pa[k].numpy(), pb[k].numpy()) for k in pa)


def test_importing_syllabus_leaves_numpys_error_state_alone():
    """syllabus.curricula sets np.seterr(all='raise') on import; it is restored at once."""
    code = ("import numpy as np\n"
            "from bocurriculum.training.syllabus import _classes\n"
            "before = np.geterr()\n"
            "_classes()\n"
            "assert np.geterr() == before, np.geterr()\n"
            "np.float64(1e-300) * np.float64(1e-300)  # an underflow, which must not raise\n")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_make_env_needs_the_runs_syllabus_curriculum():
    from bocurriculum.curriculum import CurriculumSchedule
    from bocurriculum.training import make_env

    with pytest.raises(ValueError, match="build its sampler once with the run's config"):
        make_env(CFG, CurriculumSchedule(curriculum("plr")))


def test_a_family_that_rebuilds_its_env_is_refused_before_training():
    import types

    family = types.SimpleNamespace(name="rebuilder", apply="rebuild")
    for sampling in SAMPLINGS:
        with pytest.raises(ConfigError, match="rebuilds its env"):
            sampler_class(sampling).check(family)


def test_a_failing_curriculum_thread_fails_the_reset_at_once():
    """An error in the curriculum's thread reaches the env's reset (not a 60 s hang)."""
    from bocurriculum.curriculum import CurriculumSchedule, build_sampler
    from bocurriculum.training import make_env

    schedule = CurriculumSchedule(curriculum("learning-progress"))
    owner = build_sampler(schedule, CFG)
    assert isinstance(owner, syl.LearningProgressSampler)

    def broken(k=1):
        raise FloatingPointError("underflow")

    owner.unwrapped.sample = broken
    env = make_env(CFG, owner)
    t0 = time.time()
    with pytest.raises(RuntimeError, match="failed in its thread.*underflow"):
        env.reset(seed=0)
    assert time.time() - t0 < 10
    env.close()
