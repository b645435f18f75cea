import math

import numpy as np
import pytest

from bocurriculum.envs.scripted import TrackFollower
from bocurriculum.evaluation import episode_specs, evaluate, read_csv, summarize, write_csv
from bocurriculum.families.carracing import FAMILY as CR
from bocurriculum.families.carracing import episode_result

ENV = {"obs_type": "state", "frame_skip": 2}


class Idle:
    """Never moves: no tiles beyond the start, no collisions, never on grass."""

    def __call__(self, envs, seeds):
        return lambda obs, active: np.zeros((len(envs), 3), dtype=np.float32)


class Followers:
    """The scripted centre-line driver, one per env."""

    def __init__(self, lateral=0.0):
        self.lateral = lateral

    def __call__(self, envs, seeds):
        drivers = [TrackFollower(e, lateral=self.lateral) for e in envs]
        return lambda obs, active: np.stack([d() for d in drivers])


class GrassDriver:
    """Full throttle, hard right: leaves the road at once."""

    def __call__(self, envs, seeds):
        return lambda obs, active: np.tile(np.array([1.0, 1.0, 0.0], np.float32), (len(envs), 1))


def test_idle_policy_has_known_metrics():
    res = evaluate(episode_specs(CR.eval_set("easy"), 3), Idle(), ENV, CR)
    for r in res:
        assert r.steps == 1000 and r.length == 500 and r.collisions == 0
        assert r.grass_steps == 0 and not r.lap_complete
        assert r.episode_return == pytest.approx(-100.0 + 1000.0 / r.tiles_total * r.tiles_visited)
    s = summarize(res, CR)
    assert s["collisions"] == 0 and s["grass_fraction"] == 0 and s["lap_rate"] == 0


def test_follower_drives_far_and_hits_obstacles_on_its_line():
    res = evaluate(episode_specs(CR.eval_set("bucket5"), 4), Followers(), ENV, CR, batch_size=4)
    s = summarize(res, CR)
    assert s["tiles_visited"] > 100
    assert 0 < s["collision_ratio"] <= 1
    assert all(r.collisions <= r.obstacles for r in res)


def test_grass_driver_is_mostly_on_grass():
    s = summarize(evaluate(episode_specs(CR.eval_set("easy"), 2), GrassDriver(), ENV, CR), CR)
    assert s["grass_fraction"] > 0.8


def _result(ret, steps, tiles, obstacles, collisions, grass, lap):
    return episode_result(seed=1, turn_rate=0.31, obstacle_prob=0.05, episode_return=ret,
                         length=steps // 2, steps=steps, tiles_visited=tiles, tiles_total=300,
                         obstacles=obstacles, collisions=collisions, grass_steps=grass,
                         lap_complete=lap)


def test_summary_of_a_fixed_list_is_the_hand_computed_one():
    results = [
        _result(100.0, 1000, 200, 4, 1, 100, False),  # grass 0.1, collision ratio 1/4
        _result(-50.0, 500, 100, 0, 0, 250, False),  # grass 0.5, no obstacles: no ratio
        _result(250.0, 800, 300, 5, 5, 0, True),  # grass 0.0, collision ratio 1
    ]
    assert summarize(results, CR) == {
        "episodes": 3,
        "return_mean": 100.0,  # (100 - 50 + 250) / 3
        "return_std": pytest.approx(math.sqrt(15_000)),  # deviations 0, -150, 150 (population)
        "collision_ratio": 0.625,  # (1/4 + 5/5) / 2, over the episodes with obstacles
        "tiles_visited": 200.0,
        "grass_fraction": pytest.approx(0.2),  # (0.1 + 0.5 + 0) / 3
        "collisions": 2.0,
        "lap_rate": pytest.approx(1 / 3),
    }
    one = summarize(results[1:2], CR)
    assert one["return_std"] == 0.0 and math.isnan(one["collision_ratio"])
    with pytest.raises(ValueError, match="no episode results"):
        summarize([], CR)


def test_results_round_trip_through_csv(tmp_path):
    res = evaluate(episode_specs(CR.eval_set("hard"), 5), Followers(lateral=2.0), ENV, CR)
    write_csv(res, tmp_path / "e.csv")
    assert read_csv(tmp_path / "e.csv", CR) == res
    assert any(r.obstacles for r in res)  # the list holds ratios, not only NaNs


def test_workers_give_the_same_results_in_the_same_order():
    specs = episode_specs(CR.eval_set("hard"), 4)
    one = evaluate(specs, Followers(), {**ENV, "max_steps": 300}, CR, workers=1, batch_size=2)
    two = evaluate(specs, Followers(), {**ENV, "max_steps": 300}, CR, workers=2, batch_size=2)
    assert one == two
    assert [r.seed for r in two] == [s.seed for s in specs]


def test_stochastic_results_do_not_depend_on_batching(tmp_path):
    import gymnasium as gym
    from stable_baselines3 import PPO

    from bocurriculum.envs import ENV_ID
    from bocurriculum.training import ModelPolicy

    env = gym.make(ENV_ID, **ENV)
    PPO("MlpPolicy", env, policy_kwargs={"net_arch": [8]}, seed=0, device="cpu").save(
        tmp_path / "m.zip")
    specs = episode_specs(CR.eval_set("hard"), 4)
    small = {**ENV, "max_steps": 200}
    a = evaluate(specs, ModelPolicy(path=tmp_path / "m.zip", mode="stochastic"), small, CR,
                 batch_size=4)
    b = evaluate(specs, ModelPolicy(path=tmp_path / "m.zip", mode="stochastic"), small, CR,
                 batch_size=1)
    assert a == b


def test_stochastic_mode_samples_the_clipped_gaussian_and_mean_mode_is_its_expectation():
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO

    from bocurriculum.envs import ENV_ID
    from bocurriculum.training import ModelPolicy
    from bocurriculum.training.policy import expected_clipped

    env = gym.make(ENV_ID, **ENV)
    model = PPO("MlpPolicy", env, policy_kwargs={"net_arch": [8], "log_std_init": -0.7},
                seed=0, device="cpu")
    obs, _ = env.reset(seed=0)
    n = 4000
    batch = np.repeat(obs[None], n, axis=0)
    active = np.ones(n, dtype=bool)
    with torch.no_grad():
        dist = model.policy.get_distribution(model.policy.obs_to_tensor(obs[None])[0])
        mu = dist.distribution.mean.numpy()[0].astype(np.float64)
        sigma = dist.distribution.stddev.numpy()[0].astype(np.float64)
    low, high = env.action_space.low, env.action_space.high
    samples = ModelPolicy(model=model, mode="stochastic")([], list(range(n)))(batch, active)
    clipped = np.clip(mu + sigma * np.random.default_rng(1).standard_normal((n, 3)), low, high)
    # The samples have the spread of clip(N(mu, sigma)), not the single action clip(mu)...
    assert np.allclose(samples.std(axis=0), clipped.std(axis=0), rtol=0.1)
    assert samples.std(axis=0).min() > 0.1
    # ... and their mean is E[clip(X)], the "mean" mode's action.
    expected = expected_clipped(mu[None], sigma[None], low, high)[0]
    assert np.allclose(samples.mean(axis=0), expected, atol=4 * sigma / math.sqrt(n))
    mean_mode = ModelPolicy(model=model, mode="mean")([], [0])(obs[None], active[:1])[0]
    assert np.allclose(mean_mode, expected)
    again = ModelPolicy(model=model, mode="stochastic")([], list(range(n)))(batch, active)
    assert np.array_equal(samples, again)  # seeded per episode
