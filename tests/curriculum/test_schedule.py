import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv

from bocurriculum.curriculum import Curriculum, CurriculumSchedule, CurriculumWrapper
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
    a.current_params()
    b = CurriculumSchedule(cur)
    b.load_state_dict(a.state_dict())
    assert b.state_dict() == a.state_dict()
