"""The plan and the measured estimate that `bocurriculum run` (and --dry-run) prints."""

import pytest

from bocurriculum.config import load_config
from bocurriculum.study.estimate import describe_plan, estimate_seconds, plan_counts

RATES = {"train_s_per_step": 1e-3, "env_s_per_step": 1e-4}  # seconds per agent timestep


def test_a_real_measurement_names_only_the_steps_the_study_has(tmp_path):
    cfg = load_config("smoke", overrides={"study": {"schemes": ["default", "manual"]}})
    text = describe_plan(cfg, tmp_path / "study")
    estimate = text.splitlines()[-1]
    assert "training timesteps/s" in estimate and "baselines" in estimate
    for absent in ("random search", "confirmation", "search ", "searched schemes"):
        assert absent not in estimate, estimate
    assert not (tmp_path / "study").exists()  # a plan writes nothing


def test_steps_without_runs_cost_nothing_and_the_others_scale_with_their_runs():
    cfg = load_config("quick")
    n = plan_counts(cfg)
    assert n["random_runs"] == 0 and n["baseline_runs"] == 10 and n["bo_runs"] == 5
    est = estimate_seconds(cfg, RATES)
    assert est["random_search"] == 0
    # 2 runs at once: 10 baseline runs take 5 run times, the 5 BO runs 3
    assert est["baselines"] == 5 * est["training_run"]
    assert est["bo_runs"] == 3 * est["training_run"]
    # the tests fill the slot the odd fifth BO run leaves: evaluation adds only the rest
    tests = n["test_episodes"] * cfg.env.max_steps / cfg.env.frame_skip * RATES["env_s_per_step"]
    assert tests / 2 < est["training_run"] / 2 and est["evaluation"] == 0  # all fits beside
    slow = estimate_seconds(cfg, {**RATES, "env_s_per_step": 1e-2})  # 100x slower tests
    tests = 100 * tests
    rest = 5 * slow["training_run"] / 2 + tests / 2 - slow["bo_runs"]
    assert 0 < slow["evaluation"] == pytest.approx(rest)
    assert slow["evaluation"] < tests / 2
    doubled = estimate_seconds(cfg, {k: 2 * v for k, v in RATES.items()})
    assert doubled["training_run"] == 2 * est["training_run"]


THREE_LEVELS = """
import dataclasses
import importlib.util

from bocurriculum.evaluation import EvalSet, SettingSets

spec = importlib.util.spec_from_file_location("cartpole_example", {example!r})
cp = importlib.util.module_from_spec(spec)
spec.loader.exec_module(cp)
LEVELS = {{"short": (0.5, 10.0), "middling": (1.1, 7.0), "long": (1.7, 4.0)}}
FAMILY = dataclasses.replace(
    cp.FAMILY, name="three-levels",
    eval_sets={{**{{k: v for k, v in cp.FAMILY.eval_sets.items() if not k.startswith("bucket")}},
               **{{k: EvalSet(k, cp.NAMES, (p,)) for k, p in LEVELS.items()}}}},
    setting_sets={{"pole": SettingSets("easy", "hard", tuple(LEVELS))}})
"""


def test_the_plan_counts_and_names_the_family_s_own_levels(tmp_path):
    from pathlib import Path

    example = Path(__file__).resolve().parents[2] / "examples" / "cartpole_family.py"
    path = tmp_path / "three_levels.py"
    path.write_text(THREE_LEVELS.format(example=str(example)))
    cfg = load_config("smoke", overrides={"env": {"family": f"{path}:FAMILY"}})
    text = describe_plan(cfg, tmp_path / "study", measure=False)
    e, seeds = cfg.eval, len(cfg.seed_plan().final)
    assert (f"(easy, hard, hard stochastic: {e.test_episodes} episodes; 3 levels (short, "
            f"middling, long) x {e.bucket_episodes})") in text, text
    assert "5 levels" not in text
    per_agent = 3 * e.test_episodes + 3 * e.bucket_episodes
    assert plan_counts(cfg)["test_episodes"] == 3 * seeds * per_agent
    # CarRacing's five levels; another setting's sets by their own names
    kappa = describe_plan(load_config("smoke", overrides={"setting": "turn_rate"}),
                          tmp_path / "study", measure=False)
    assert ("(kappa_easy, kappa_hard, kappa_hard stochastic: 4 episodes; 5 levels "
            "(kappa_bucket1..kappa_bucket5) x 2)") in kappa


def test_the_pixels_preset_is_the_quick_study_on_the_paper_s_observation():
    quick, pixels = load_config("quick"), load_config("pixels")
    assert pixels.env.obs_type == "pixels" and quick.env.obs_type == "state"
    assert pixels.search == quick.search and pixels.eval == quick.eval
    assert pixels.train == quick.train
    assert plan_counts(pixels) == plan_counts(quick)
    # the paper's observation: 96x96 RGB frames
    from bocurriculum.envs.car_racing import CarRacingObstacles

    env = CarRacingObstacles(**pixels.env.kwargs())
    assert env.observation_space.shape == (96, 96, 3)
    env.close()


def test_the_power_line_plans_seeds_from_the_directory_or_the_stated_sd(tmp_path):
    import json

    from bocurriculum.config import from_dict
    from bocurriculum.errors import ConfigError
    from bocurriculum.stats import detectable_difference
    from bocurriculum.study.estimate import power_line

    smoke = load_config(preset="smoke")  # 2 final seeds: no distribution-free verdict
    assert "2 final seeds give no verdict on the paired median difference" in power_line(
        smoke, tmp_path)
    cfg = load_config(preset="smoke", overrides={"eval": {"seeds": 6}})
    n = len(cfg.seed_plan().final)
    line = power_line(cfg, tmp_path)
    assert f"{n} final seeds resolve a paired median difference of " \
           f"{detectable_difference(100.0, n, estimand='median'):.3g} at 80% power" in line
    assert "study.detect_sd" in line and "95% interval" not in line
    mean = from_dict({**cfg.to_dict(), "study": {**cfg.to_dict()["study"], "estimand": "mean"}})
    assert f"paired mean difference of {detectable_difference(100.0, n, estimand='mean'):.3g}" \
        in power_line(mean, tmp_path)
    # tested runs in the directory: their paired spread is used
    ref = cfg.study.compared_with
    other = next(s for s in cfg.study.schemes if s != ref)
    summary = {ref: {str(s): {"hard": {"return_mean": 500.0}} for s in (1, 2, 3)},
               other: {str(s): {"hard": {"return_mean": 500.0 + 10.0 * s}} for s in (1, 2, 3)}}
    (tmp_path / "eval").mkdir()
    (tmp_path / "eval" / "summary.json").write_text(json.dumps(summary))
    line = power_line(cfg, tmp_path)
    assert f"sd of a seed's difference 10, measured in {tmp_path} (2 degrees" in line
    # 2 degrees of freedom: the sd's 95% interval is wide, and so is the seed range
    assert "the sd's 95% interval [5.21, 62.8] puts the seeds for" in line
    # in every setting the summary's label is "hard", whatever the set's name (x_hard...)
    harder = load_config(preset="smoke", overrides={"setting": "harder"})
    assert "measured in" in power_line(harder, tmp_path)
    # study.detect chooses the number of final seeds
    planned = from_dict({**cfg.to_dict(), "study": {**cfg.to_dict()["study"], "detect": 60.0}})
    from bocurriculum.stats import seeds_to_detect
    assert len(planned.seed_plan().final) == seeds_to_detect(60.0, 100.0) == 37
    with pytest.raises(ConfigError, match="study.estimand must be one of"):
        from_dict({**cfg.to_dict(), "study": {**cfg.to_dict()["study"], "estimand": "mode"}})
    with pytest.raises(ConfigError, match="study.primary must name two different schemes"):
        from_dict({**cfg.to_dict(), "study": {**cfg.to_dict()["study"], "primary": ["bo"]}})
    with pytest.raises(ConfigError, match="study.primary: 'hard' is not one of"):
        from_dict({**cfg.to_dict(), "study": {**cfg.to_dict()["study"],
                                              "primary": ["bo", "hard"]}})
    with pytest.raises(ConfigError, match="study.detect must be a finite number >= 0"):
        from_dict({**cfg.to_dict(), "study": {**cfg.to_dict()["study"], "detect": -5}})


# ------------------------------------------------------------------ the throughput cache
@pytest.fixture(autouse=True)
def _cache_dir(tmp_path, monkeypatch):
    """Every test here caches in its own directory, never in the user's."""
    monkeypatch.setenv("BOCURRICULUM_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


@pytest.fixture
def measured(monkeypatch):
    """The measurements made, in place of real ones (each returns different rates)."""
    from bocurriculum.study import estimate

    calls = []

    def fake(cfg, processes=1):
        calls.append((cfg, processes))
        return {"train_s_per_step": 1e-3 * len(calls), "env_s_per_step": 1e-4 * len(calls)}

    monkeypatch.setattr(estimate, "measure_throughput", fake)
    return calls


def test_the_rates_are_measured_once_then_read_from_the_cache(_cache_dir, measured):
    import json

    from bocurriculum.study.estimate import cached_throughput, throughput_fingerprint

    cfg = load_config("smoke")
    rates, when = cached_throughput(cfg, processes=1)
    assert len(measured) == 1 and when is None  # measured now
    data = json.loads((_cache_dir / "throughput.json").read_text())
    (entry,) = data["entries"].values()
    assert entry["rates"] == rates and entry["fingerprint"] == throughput_fingerprint(cfg, 1)
    again, when = cached_throughput(cfg, processes=1)
    assert len(measured) == 1 and again == rates and when == entry["measured"]
    # the seed changes the tracks, not the speed: the same entry
    assert cached_throughput(cfg.replace(train={"seed": 3}), 1)[1] == entry["measured"]
    assert len(measured) == 1
    # asked to, it measures again and replaces the entry
    fresh, when = cached_throughput(cfg, processes=1, remeasure=True)
    assert len(measured) == 2 and when is None and fresh != rates
    assert cached_throughput(cfg, processes=1)[0] == fresh and len(measured) == 2


def test_the_plan_says_its_rates_are_cached_and_when_they_were_measured(tmp_path, measured):
    cfg = load_config("smoke", overrides={"study": {"schemes": ["default", "manual"]}})
    first = describe_plan(cfg, tmp_path / "study").splitlines()[-1]
    assert "1,000 training timesteps/s; estimate:" in first and "cached" not in first
    second = describe_plan(cfg, tmp_path / "study").splitlines()[-1]
    assert len(measured) == 1
    assert "1,000 training timesteps/s (cached, measured 20" in second
    assert second.split("; estimate:")[1] == first.split("; estimate:")[1]


@pytest.mark.parametrize("change", ["processes", "n_envs", "frame_skip", "obs_type", "n_epochs",
                                    "setting", "cpu", "torch"])
def test_another_fingerprint_measures_again(change, measured, monkeypatch):
    from bocurriculum.study import estimate

    cfg = load_config("smoke")
    processes = 1
    estimate.cached_throughput(cfg, processes)
    if change == "processes":
        processes = 2
    elif change == "n_envs":
        cfg = cfg.replace(train={"n_envs": 3})
    elif change == "frame_skip":
        cfg = cfg.replace(env={"frame_skip": 2})
    elif change == "obs_type":
        cfg = cfg.replace(env={"obs_type": "pixels"})
    elif change == "n_epochs":
        cfg = cfg.replace(ppo={"n_epochs": 3})
    elif change == "setting":
        cfg = cfg.replace(setting="harder")
    elif change == "cpu":
        monkeypatch.setattr(estimate, "_cpu_model", lambda: "another CPU")
    else:
        from importlib import metadata

        real = metadata.version
        monkeypatch.setattr(metadata, "version",
                            lambda d: "0.0-other" if d == "torch" else real(d))
    rates, when = estimate.cached_throughput(cfg, processes)
    assert len(measured) == 2 and when is None
    assert rates == {"train_s_per_step": 2e-3, "env_s_per_step": 2e-4}
    # both kept: the other one still comes from the cache
    cache = estimate.throughput_cache_path().parent
    monkeypatch.undo()
    monkeypatch.setattr(estimate, "measure_throughput", lambda *a: pytest.fail("measured"))
    monkeypatch.setenv("BOCURRICULUM_CACHE_DIR", str(cache))
    assert estimate.cached_throughput(load_config("smoke"), 1)[0]["train_s_per_step"] == 1e-3


@pytest.mark.parametrize("content", [
    "{not json", "", "\x00\xff", "[1, 2]", '{"format": 99, "entries": {}}',
    '{"format": 1, "entries": []}', "bad rates"])
def test_a_corrupt_cache_is_ignored_and_replaced(content, _cache_dir, measured):
    import json

    from bocurriculum.study.estimate import (
        _fingerprint_key,
        cached_throughput,
        throughput_fingerprint,
    )

    cfg = load_config("smoke")
    _cache_dir.mkdir()
    path = _cache_dir / "throughput.json"
    if content == "bad rates":  # the right entry, with rates no measurement gives
        fp = throughput_fingerprint(cfg, 1)
        content = json.dumps({"format": 1, "entries": {_fingerprint_key(fp): {
            "measured": "2020-01-01 00:00", "fingerprint": fp,
            "rates": {"train_s_per_step": -1, "env_s_per_step": "fast"}}}})
    path.write_bytes(content.encode("latin-1"))
    rates, when = cached_throughput(cfg, 1)
    assert len(measured) == 1 and when is None
    data = json.loads(path.read_text())  # replaced by a good one
    assert [e["rates"] for e in data["entries"].values()] == [rates]
    assert cached_throughput(cfg, 1) == (rates, next(iter(data["entries"].values()))["measured"])


def test_a_cache_it_cannot_read_or_write_still_gives_the_plan(tmp_path, _cache_dir, measured):
    (_cache_dir / "throughput.json").mkdir(parents=True)  # a directory where the file goes
    cfg = load_config("smoke", overrides={"study": {"schemes": ["default", "manual"]}})
    for n in (1, 2):
        assert "training timesteps/s; estimate:" in describe_plan(cfg, tmp_path / "s")
        assert len(measured) == n  # measured each time, never broken


def test_the_cache_lives_in_the_user_s_cache_directory(monkeypatch, tmp_path):
    from pathlib import Path

    from bocurriculum.study.estimate import throughput_cache_path

    assert throughput_cache_path() == tmp_path / "cache" / "throughput.json"
    monkeypatch.delenv("BOCURRICULUM_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert throughput_cache_path() == tmp_path / "xdg" / "bocurriculum" / "throughput.json"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative")  # ignored, as the XDG spec says
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert throughput_cache_path() == Path(tmp_path / "home/.cache/bocurriculum/throughput.json")
