"""Shared training prefixes (bocurriculum.training.prefixes): a run that forks from another
run's first-stage checkpoint trains exactly the episodes, validations and weights it would
have trained alone; runs that do not share a prefix never fork."""

import csv
import json

import numpy as np
import pytest

from bocurriculum.config import load_config
from bocurriculum.curriculum import Curriculum
from bocurriculum.families import get_setting
from bocurriculum.training import train
from bocurriculum.training.prefixes import PrefixStore, first_stage_episodes, prefix_key

CFG = load_config("smoke", overrides={"train": {"episodes": 40}})
STAGES = get_setting("both").stages
DEFAULT = Curriculum.constant(STAGES[0], 40)


def curriculum(first: int, stages=(0, 3)) -> Curriculum:
    """Stage ``stages[0]`` for ``first`` episodes, then ``stages[1]``."""
    return Curriculum.from_changepoints([first], [STAGES[stages[0]], STAGES[stages[1]]], 40)


def read(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def params(path):
    from stable_baselines3 import PPO

    model = PPO.load(path, device="cpu")
    return {k: v.detach().numpy().copy() for k, v in model.policy.state_dict().items()}


def same_weights(a, b) -> bool:
    pa, pb = params(a / "model_final.zip"), params(b / "model_final.zip")
    return all(np.array_equal(pa[k], pb[k]) for k in pa)


@pytest.mark.slow
def test_a_forked_run_equals_the_run_trained_alone(tmp_path):
    store = tmp_path / "prefixes"
    train(CFG, DEFAULT, tmp_path / "default", seed=4, progress=False, prefixes=store)
    entries = sorted(p.name for p in store.glob("*/ep-*"))
    assert entries, "PPO-Default offered no checkpoint"  # every one of its checkpoints
    cur = curriculum(20)
    forked = train(CFG, cur, tmp_path / "forked", seed=4, progress=False, prefixes=store)
    alone = train(CFG, cur, tmp_path / "alone", seed=4, progress=False)
    info = json.loads((tmp_path / "forked" / "forked.json").read_text())
    assert 0 < info["episodes"] <= info["started"] < 20
    assert forked.forked_episodes == info["episodes"] and alone.forked_episodes == 0
    assert forked.resumed == 0  # a fork starts a run, it does not resume it
    assert read(tmp_path / "forked" / "episodes.csv") == read(tmp_path / "alone" / "episodes.csv")
    assert forked.evaluations == alone.evaluations
    assert forked.switches == alone.switches
    assert same_weights(tmp_path / "forked", tmp_path / "alone")
    # the check can fail: another curriculum from the same prefix trains other weights
    other = train(CFG, curriculum(12), tmp_path / "other", seed=4, progress=False,
                  prefixes=store)
    assert other.forked_episodes < 12 and not same_weights(tmp_path / "other",
                                                            tmp_path / "alone")


@pytest.mark.slow
def test_only_runs_with_the_same_prefix_fork(tmp_path):
    store = tmp_path / "prefixes"
    train(CFG, DEFAULT, tmp_path / "default", seed=4, progress=False, prefixes=store)
    # another seed, another first stage, another learning rate: other keys, no fork
    runs = {"seed": {"seed": 5}, "stage": {"seed": 4, "cur": curriculum(20, (1, 3))},
            "lr": {"seed": 4, "learning_rate": 1e-4}}
    for name, kw in runs.items():
        cur = kw.pop("cur", curriculum(20))
        res = train(CFG, cur, tmp_path / name, progress=False, prefixes=store, **kw)
        assert res.forked_episodes == 0, name
    # a first stage no longer than every offered checkpoint's episode count: no fork
    first = min(int(p.name[3:]) for p in store.glob("*/ep-*"))
    assert train(CFG, curriculum(first), tmp_path / "short", seed=4, progress=False,
                 prefixes=store).forked_episodes == 0
    # share_prefixes off: no fork and nothing offered
    off = load_config("smoke", overrides={"train": {"episodes": 40, "share_prefixes": False}})
    assert train(off, curriculum(20), tmp_path / "off", seed=4, progress=False,
                 prefixes=tmp_path / "other-store").forked_episodes == 0
    assert not (tmp_path / "other-store").exists()


def test_which_curricula_share_and_their_keys():
    assert first_stage_episodes(DEFAULT) == float("inf")
    assert first_stage_episodes(curriculum(20)) == 20.0
    uniform = Curriculum.drawn(STAGES, 40, "uniform")
    assert first_stage_episodes(uniform) is None and prefix_key({}, 1e-3, 4, uniform) is None
    ident = load_config("smoke").identity()
    assert prefix_key(ident, 1e-3, 4, DEFAULT) == prefix_key(ident, 1e-3, 4, curriculum(9))
    assert prefix_key(ident, 1e-3, 4, DEFAULT) != prefix_key(ident, 1e-3, 5, DEFAULT)
    assert PrefixStore.for_run(None, ident, 1e-3, 4, DEFAULT) is None


def test_a_half_written_entry_is_never_used(tmp_path):
    store = PrefixStore(tmp_path, "k", 20.0)
    (tmp_path / "k" / "ep-000010").mkdir(parents=True)  # no state.json: cut off
    (tmp_path / "k" / ".tmp-x").mkdir()
    assert store.best_entry() is None
    with pytest.raises(ValueError):
        int("ep-x"[3:])


def test_the_saving_counts_the_forked_episodes_of_the_runs_that_share(tmp_path):
    from bocurriculum.training.prefixes import saving

    def run(path, episodes, forked=None):
        path.mkdir(parents=True)
        data = {"episodes": episodes, **({} if forked is None else {"forked_episodes": forked})}
        (path / "summary.json").write_text(json.dumps(data))

    run(tmp_path / "runs" / "default" / "seed_04", 40, 0)
    run(tmp_path / "runs" / "manual" / "seed_04", 40, 16)
    run(tmp_path / "search" / "trials" / "trial_001" / "seed_00", 40, 8)
    run(tmp_path / "runs" / "hard" / "seed_04", 40)  # trained before prefixes: not counted
    assert saving(tmp_path) == (3, 120, 24)
