"""The appendix settings wire the right environments and evaluation sets."""

import pytest

from bocurriculum.config import load_config
from bocurriculum.curriculum import get_setting
from bocurriculum.evaluation import get_set
from bocurriculum.study.pipeline import Study, default_curriculum, warmup_design


@pytest.mark.parametrize(
    "setting, default, hard, p_values",
    [
        ("both", {"turn_rate": 0.31, "obstacle_prob": 0.05}, "hard", None),
        ("turn_rate", {"turn_rate": 0.31, "obstacle_prob": 0.0}, "kappa_hard", {0.0}),
        ("obstacles", {"turn_rate": 0.31, "obstacle_prob": 0.05}, "p_hard", None),
    ],
)
def test_setting_wiring(tmp_path, setting, default, hard, p_values):
    cfg = load_config("smoke", overrides={"setting": setting})
    assert default_curriculum(cfg).stages[0].params == default
    jobs = Study(cfg, tmp_path).evaluation_jobs()
    hard_sets = {s for _, s, label, _ in jobs if label == "hard"}
    assert hard_sets == {hard}
    if p_values is not None:
        ps = {p for _, s, *_ in jobs for _, p in get_set(s).params}
        assert ps == p_values
    stages = get_setting(setting).manual_curriculum(1000).stages
    if setting == "turn_rate":
        assert all(s.params["obstacle_prob"] == 0 for s in stages)
    if setting == "obstacles":
        assert all(s.params["turn_rate"] == 0.31 for s in stages)


def test_warmup_is_the_authors_design_and_contains_the_manual_curriculum():
    both = get_setting("both")
    assert warmup_design(both, 1000, 5) == [list(p) for p in both.warmup]
    assert list(both.manual) in warmup_design(both, 1000, 5)
    scaled = warmup_design(both, 400, 5)
    assert [round(v * 0.4) for v in both.manual] in scaled
    # Other counts fall back to points evenly spaced along the diagonal of the bounds.
    pts = warmup_design(both, 1000, 3)
    assert len(pts) == 3 and all(lo <= v <= hi for p in pts for v, (lo, hi) in
                                 zip(p, both.bounds))


def test_tiny_budgets_keep_valid_bounds_for_every_setting():
    for name in ("both", "turn_rate", "obstacles"):
        for lo, hi in get_setting(name).scaled_bounds(12):
            assert hi > lo


def test_a_budget_too_small_for_the_setting_fails_before_any_work(tmp_path):
    from bocurriculum.errors import ConfigError

    cfg = load_config("smoke", overrides={"setting": "obstacles", "train": {"episodes": 3},
                                          "search": {"n_warmup": 5}})
    with pytest.raises(ConfigError, match="train.episodes = 3 is too small for setting"):
        Study(cfg, tmp_path / "study").open()
    assert not (tmp_path / "study").exists()
