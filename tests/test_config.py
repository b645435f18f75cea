import pytest

from bocurriculum.config import PRESETS, load_config, preset_text
from bocurriculum.errors import ConfigError

# Agent timesteps of one training run: episodes x max_steps physics steps / frame_skip, read
# off the preset files by hand.
TIMESTEPS = {
    "smoke": 12 * 200 // 4,  # 600
    "quick": 400 * 1000 // 4,  # 100 000 (README: "400 episodes (100k steps)")
    "benchmark": 400 * 1000 // 4,  # the quick budget, every scheme
    "gate": 1000 * 1000 // 4,  # 250 000: the paper's 1000 episodes at action repeat 4
    "harder-search": 1000 * 1000 // 4,  # the gate's runs, in the harder setting
    "pixels": 400 * 1000 // 4,  # the quick budget on pixels
    "paper": 1000 * 1000 // 1,  # 1 000 000 (the paper's 1M steps)
}


@pytest.mark.parametrize("name", PRESETS)
def test_every_preset_loads_with_its_training_length(name):
    cfg = load_config(name)
    assert cfg.preset == name and cfg.total_timesteps == TIMESTEPS[name]
    assert set(TIMESTEPS) == set(PRESETS)


def test_the_harder_search_preset_races_and_adds_rounds():
    cfg = load_config("harder-search")
    assert cfg.setting == "harder" and cfg.search.space == "fractions"
    assert set(cfg.study.schemes) >= {"default", "manual", "hard", "bo"}
    assert cfg.study.primary_comparison() == ("bo", "manual")
    assert cfg.race_rounds() == (2, 4) and cfg.final_rounds()[0] >= 10
    plan = cfg.seed_plan()
    assert plan.confirm == (2, 3, 4, 5) and plan.final[0] == 6  # the race's seeds first


def test_a_race_is_validated():
    for search, match in (
            ({"race_seeds": 2}, "must be 0 .no race. or more than"),
            ({"race_seeds": 4, "confirm_seeds": 1}, "start with search.confirm_seeds >= 2"),
            ({"race_seeds": 4, "confirm_top": 0}, "set search.confirm_top >= 1"),
            ({"race_seeds": 4, "incumbent": "hard", "space": "changepoints"},
             ("not a point of the changepoints space .it holds .'manual'..; use "
              "search.space = 'fractions'")),
            ({"race_seeds": 4, "incumbent": "uniform"}, "must be one of")):
        with pytest.raises(ConfigError, match=match):
            load_config("smoke", overrides={"search": {"confirm_seeds": 2, **search}})


def test_total_timesteps_rounds_partial_agent_steps_down(tmp_path):
    text = "[train]\nepisodes = 123\n[env]\nmax_steps = 999\nframe_skip = 4\n"
    cfg = load_config("quick", write(tmp_path, text))
    assert cfg.total_timesteps == 30_719  # 123 * 999 / 4 = 30 719.25


def test_paper_preset_is_the_paper():
    cfg = load_config("paper")
    assert cfg.env.obs_type == "pixels" and cfg.env.frame_skip == 1
    assert cfg.total_timesteps == 1_000_000
    assert (cfg.ppo.n_steps, cfg.ppo.batch_size, cfg.ppo.n_epochs) == (1000, 1000, 10)
    assert cfg.ppo.learning_rate == 5e-4
    assert (cfg.search.n_warmup, cfg.search.n_trials) == (5, 14)
    assert cfg.eval.test_episodes == 500


def write(tmp_path, text):
    path = tmp_path / "c.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "text, match",
    [
        ("[train]\nepisodse = 5\n", r"unknown config key train.'episodse'"),
        ("[trian]\nepisodes = 5\n", r"unknown config key 'trian'"),
        ("[train]\nepisodes = 'many'\n", "train.episodes must be an integer; got 'many'"),
        ("[train]\nepisodes = 1\n", "train.episodes must be >= 2; got 1"),
        ("[train]\nseed = 100\n", r"train.seed must be in \[0, 100\); got 100"),
        ("[ppo]\nlearning_rate = 2.0\n", r"ppo.learning_rate must be in \(0, 1\); got 2.0"),
        ("[search]\nexecutor = 'slurm'\n", r"search.executor must be one of \['local', 'ray'\]"),
        ("[env]\nobs_type = 'lidar'\n", "env.obs_type"),
        ("setting = 'rain'\n", "setting must be one of"),
        ("[eval]\nvideo = 1\n", "eval.video must be true or false"),
        ("[ppo]\nnet_arch = [64, 0]\n", "net_arch"),
        ("[train\n", "not valid TOML"),
        # seed ranges that would meet: tracks of the next training seed, reserved episodes
        ("[train]\nn_envs = 10001\n", r"train.n_envs must be <= 10,000 \(each training seed"),
        ("[train]\neval_episodes = 100001\n", r"train.eval_episodes must be <= 100,000"),
        ("[search]\nfinal_eval_episodes = 900001\n", "search.final_eval_episodes must be <= 900,000"),
    ],
)
def test_bad_config_files_name_key_rule_and_value(tmp_path, text, match):
    with pytest.raises(ConfigError, match=match):
        load_config("quick", write(tmp_path, text))


def test_overrides_merge_over_the_preset(tmp_path):
    cfg = load_config("quick", write(tmp_path, "[train]\nepisodes = 123\n"),
                      {"search": {"parallel": 1}})
    assert cfg.train.episodes == 123 and cfg.search.parallel == 1
    assert cfg.train.n_envs == load_config("quick").train.n_envs


def test_missing_file_and_unknown_preset():
    with pytest.raises(ConfigError, match="does not exist"):
        load_config("quick", "/nonexistent.toml")
    with pytest.raises(ConfigError, match="preset must be one of"):
        preset_text("huge")


def test_gate_preset_trains_fixed_schemes_at_the_papers_length_with_10_seeds():
    cfg = load_config("gate")
    assert cfg.train.episodes == 1000 and cfg.eval.seeds >= 10
    assert "bo" not in cfg.study.schemes and cfg.study.compared_with == "default"
    assert set(cfg.study.schemes) == {"default", "manual", "paper-bo", "hard", "reverse",
                                      "uniform"}


def test_reference_must_be_one_of_the_schemes():
    from bocurriculum.errors import ConfigError

    with pytest.raises(ConfigError, match="study.reference must be one of study.schemes"):
        load_config("smoke", overrides={"study": {"schemes": ["default", "hard"],
                                                  "reference": "bo"}})
    cfg = load_config("smoke", overrides={"study": {"schemes": ["hard", "default"]}})
    assert cfg.study.compared_with == "default"  # the first in report order
