"""The study's settings reach the optimiser it builds: ``search.ucb_lambda = 0`` is pure
exploitation (not "unset"), and ``search.prior_mean`` is passed through."""

import itertools

import numpy as np
import pytest

from bocurriculum.config import from_dict, load_config
from bocurriculum.families import get_setting
from bocurriculum.study.pipeline import Study


def study_optimizer(cfg, out):
    setting = get_setting(cfg.setting)
    return Study(cfg, out, progress=False)._optimizer(
        setting, setting.scaled_bounds(cfg.train.episodes))


def test_ucb_lambda_0_in_the_config_is_kept_and_exploits(tmp_path):
    cfg = load_config("smoke", overrides={"search": {"ucb_lambda": 0.0}})
    assert cfg.search.ucb_lambda == 0.0
    assert from_dict(cfg.to_dict()).search.ucb_lambda == 0.0  # survives study.json
    opt = study_optimizer(cfg, tmp_path)
    assert opt.config.ucb_lambda == 0.0

    # exploitation: ask returns the unused point of highest posterior mean
    box = opt.bounds
    grid = [list(p) for p in itertools.product(*(range(lo, hi + 1) for lo, hi in box))
            if all(a < b for a, b in itertools.pairwise(p))]
    told = grid[:3]
    opt.tell(told, [10.0, 30.0, 20.0], noise_var=1.0)
    unused = [p for p in grid if p not in told]
    mean, std = opt.posterior(unused)
    assert np.all(std > 1.0)  # so any lambda > 0 would lift UCB above the mean
    np.testing.assert_allclose(opt.ucb(unused), mean)
    assert opt.ask() == [unused[int(np.argmax(mean))]]


@pytest.mark.parametrize(("override", "expected"), [({}, None), ({"ucb_lambda": 3.5}, 3.5)])
def test_unset_ucb_lambda_takes_the_settings(tmp_path, override, expected):
    cfg = load_config("smoke", overrides={"search": override} if override else None)
    lam = study_optimizer(cfg, tmp_path).config.ucb_lambda
    assert lam == (get_setting(cfg.setting).ucb_lambda if expected is None else expected)
    assert lam > 0


@pytest.mark.parametrize("prior_mean", ["zero", "mean"])
def test_prior_mean_reaches_the_optimizer(tmp_path, prior_mean):
    cfg = load_config("smoke", overrides={"search": {"prior_mean": prior_mean}})
    assert study_optimizer(cfg, tmp_path).config.prior_mean == prior_mean
