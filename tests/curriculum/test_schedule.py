import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv

from bocurriculum.curriculum import Curriculum, CurriculumSchedule, CurriculumWrapper, build_sampler
from bocurriculum.envs import ENV_ID


def test_two_parallel_envs_switch_at_exact_global_episode_counts():
    params = [{"turn_rate": k, "obstacle_prob": p} for k, p in
              ((0.31, 0.05), (0.41, 0.07), (0.51, 0.09), (0.61, 0.11))]
    cur = Curriculum.from_changepoints([3, 7, 10], params, budget=14)
    schedule = CurriculumSchedule(cur)
    # Episodes of different lengths per env (frame_skip 4 vs 5), so they end out of step.
    lengths = [4, 5]

    def make(k):
        return lambda: CurriculumWrapper(
            gym.make(ENV_ID, obs_type="state", max_steps=20, frame_skip=lengths[k]), schedule)

    venv = DummyVecEnv([make(0), make(1)])
    venv.seed(0)
    venv.reset()
    started = [0, 0]  # finished-episode count when each env's current episode started
    seen = []
    while schedule.episodes < 16:
        _, _, dones, infos = venv.step(np.zeros((2, 3), dtype=np.float32))
        for k in np.flatnonzero(dones):
            info = infos[k]
            expected = cur.params_at(started[k])
            assert (info["turn_rate"], info["obstacle_prob"]) == (
                expected["turn_rate"], expected["obstacle_prob"])
            seen.append(cur.stage_index(started[k]))
            # This env's next episode starts now, after this one was counted.
            started[k] = schedule.episodes - (1 if k == 0 and dones[1] else 0)
    assert set(seen) == {0, 1, 2, 3}
    stages = [s.stage for s in schedule.switches]
    assert stages == [0, 1, 2, 3]
    assert [s.episode for s in schedule.switches][1:] == [3, 7, 10]


def test_timestep_unit():
    params = [{"turn_rate": 0.31}, {"turn_rate": 0.71}]
    cur = Curriculum.from_changepoints([50], params, budget=100, unit="timesteps")
    schedule = CurriculumSchedule(cur)
    env = CurriculumWrapper(gym.make(ENV_ID, obs_type="state", max_steps=30), schedule)
    env.reset(seed=0)
    kappas = []
    for _ in range(4):
        done = False
        while not done:
            _, _, term, trunc, info = env.step(np.zeros(3, dtype=np.float32))
            done = term or trunc
        kappas.append(info["turn_rate"])
        env.reset()
    # Episodes start at timesteps 0, 30, 60, 90: the first two before the switch at 50.
    assert kappas == [0.31, 0.31, 0.71, 0.71]


def test_state_dict_round_trip():
    cur = Curriculum.from_changepoints([2], [{"turn_rate": 0.31}, {"turn_rate": 0.5}], 5)
    a = CurriculumSchedule(cur, episodes=3, timesteps=40)
    _draws(a, 1)
    b = CurriculumSchedule(cur)
    b.load_state_dict(a.state_dict())
    assert b.state_dict() == a.state_dict()


STAGES = [{"turn_rate": k, "obstacle_prob": p} for k, p in
          ((0.31, 0.05), (0.41, 0.07), (0.51, 0.09), (0.61, 0.11))]


def _draws(schedule, n):
    """``n`` episodes' parameters and stages, as the run's wrappers draw them."""
    sampler = build_sampler(schedule)
    out = []
    for _ in range(n):
        stage, params = sampler.draw()
        schedule.start_episode(stage, sampler.logs_changes)
        out.append((params, schedule.stage))
        schedule.episodes += 1
    return out


def test_uniform_sampling_draws_every_stage_equally_often_in_no_order():
    cur = Curriculum.drawn(STAGES, 1000, "uniform")
    draws = _draws(CurriculumSchedule(cur, seed=3), 4000)
    stages = np.array([s for _, s in draws])
    assert all(p == STAGES[s] for p, s in draws)
    counts = np.bincount(stages, minlength=4)
    assert np.all(np.abs(counts - 1000) < 4 * np.sqrt(1000 * 0.75))  # within 4 sd
    assert np.mean(stages[1:] != stages[:-1]) > 0.6  # drawn per episode, not in runs
    assert [s for _, s in _draws(CurriculumSchedule(cur, seed=3), 50)] == stages[:50].tolist()
    assert [s for _, s in _draws(CurriculumSchedule(cur, seed=4), 50)] != stages[:50].tolist()


def test_box_sampling_fills_the_box_the_stages_span():
    cur = Curriculum.drawn(STAGES, 1000, "box")
    draws = _draws(CurriculumSchedule(cur, seed=0), 2000)
    kappa = np.array([p["turn_rate"] for p, _ in draws])
    prob = np.array([p["obstacle_prob"] for p, _ in draws])
    assert {s for _, s in draws} == {-1}  # no stage
    assert kappa.min() >= 0.31 and kappa.max() <= 0.61 and prob.min() >= 0.05 and prob.max() <= 0.11
    assert abs(kappa.mean() - 0.46) < 0.01 and abs(prob.mean() - 0.08) < 0.002
    assert abs(np.corrcoef(kappa, prob)[0, 1]) < 0.1  # each parameter drawn on its own


def test_a_restored_schedule_continues_the_same_draws():
    cur = Curriculum.drawn(STAGES, 1000, "uniform")
    a = CurriculumSchedule(cur, seed=7)
    _draws(a, 10)
    b = CurriculumSchedule(cur, seed=7)
    b.load_state_dict(a.state_dict())
    assert _draws(a, 30) == _draws(b, 30)
