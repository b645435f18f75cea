"""The appendix settings wire the right environments and evaluation sets; their bounds,
warm-up designs and manual curricula are feasible at every preset's budget."""

import itertools

import pytest

from bocurriculum.config import load_config
from bocurriculum.curriculum import PAPER_EPISODES, ChangepointSpace
from bocurriculum.families import get_setting
from bocurriculum.families.carracing import FAMILY as _CR
from bocurriculum.families.carracing import SETTINGS

get_set = _CR.eval_set
from bocurriculum.study.pipeline import Study, default_curriculum


@pytest.mark.parametrize(
    "setting, default, hard, p_values",
    [
        ("both", {"turn_rate": 0.31, "obstacle_prob": 0.05}, "hard", None),
        ("turn_rate", {"turn_rate": 0.31, "obstacle_prob": 0.0}, "kappa_hard", {0.0}),
        ("obstacles", {"turn_rate": 0.31, "obstacle_prob": 0.05}, "p_hard", None),
        ("harder", {"turn_rate": 0.31, "obstacle_prob": 0.05}, "x_hard", None),
    ],
)
def test_setting_wiring(tmp_path, setting, default, hard, p_values):
    cfg = load_config("smoke", overrides={"setting": setting})
    assert default_curriculum(cfg).stages[0].params == default
    jobs = Study(cfg, tmp_path).evaluation_jobs()
    hard_sets = {s for _, _, s, label, _ in jobs if label == "hard"}
    assert hard_sets == {hard}
    # every (scheme, final seed) agent meets every set
    final = cfg.seed_plan().final
    for label in ("hard", "easy", "bucket1", "bucket5"):
        assert sorted((sc, sd) for sc, sd, _, lb, _ in jobs if lb == label) == sorted(
            (sc, sd) for sc in ("default", "manual", "bo") for sd in final)
    if p_values is not None:
        ps = {p for _, _, s, *_ in jobs for _, p in get_set(s).params}
        assert ps == p_values
    stages = get_setting(setting).manual_curriculum(1000).stages
    if setting == "turn_rate":
        assert all(s.params["obstacle_prob"] == 0 for s in stages)
    if setting == "obstacles":
        assert all(s.params["turn_rate"] == 0.31 for s in stages)


def test_warmup_is_the_authors_design_and_contains_the_manual_curriculum():
    both = get_setting("both")
    assert ChangepointSpace(both, 1000).warmup(5) == [list(p) for p in both.warmup]
    assert list(both.manual) in ChangepointSpace(both, 1000).warmup(5)
    scaled = ChangepointSpace(both, 400).warmup(5)
    assert [round(v * 0.4) for v in both.manual] in scaled
    # Other counts fall back to points evenly spaced along the diagonal of the bounds.
    pts = ChangepointSpace(both, 1000).warmup(3)
    assert len(pts) == 3 and all(lo <= v <= hi for p in pts for v, (lo, hi) in
                                 zip(p, both.bounds))


BUDGETS = {p: load_config(p).train.episodes for p in ("smoke", "quick", "paper")}
CASES = [(name, preset) for name in SETTINGS for preset in BUDGETS]


def _lowest_increasing_point(bounds):
    """The smallest strictly increasing integer point in the box, or None (greedy from the
    left: each coordinate as low as its bound and its left neighbour allow)."""
    point, prev = [], None
    for lo, hi in bounds:
        v = lo if prev is None else max(lo, prev + 1)
        if v > hi:
            return None
        point.append(v)
        prev = v
    return point


@pytest.mark.parametrize("name, preset", CASES)
def test_scaled_bounds_admit_a_strictly_increasing_point(name, preset):
    budget = BUDGETS[preset]
    bounds = get_setting(name).scaled_bounds(budget)
    assert len(bounds) == len(get_setting(name).stages) - 1
    assert all(isinstance(v, int) for b in bounds for v in b)
    point = _lowest_increasing_point(bounds)
    assert point is not None, f"{name} at {budget} episodes: no increasing point in {bounds}"
    assert 0 < point[0] and point[-1] < budget  # a valid curriculum of this budget
    get_setting(name).curriculum(point, budget)


@pytest.mark.parametrize("name, preset", CASES)
def test_warmup_points_are_increasing_distinct_and_inside_the_bounds(name, preset):
    setting, budget = get_setting(name), BUDGETS[preset]
    bounds = setting.scaled_bounds(budget)
    # the preset's own count, and for the real budgets the authors' five and a fallback count
    counts = {load_config(preset).search.n_warmup} | ({3, 5} if preset != "smoke" else set())
    for n in sorted(counts):
        points = ChangepointSpace(setting, budget).warmup(n)
        assert len(points) == n and len({tuple(p) for p in points}) == n, (n, points)
        for p in points:
            assert all(isinstance(v, int) for v in p), p
            assert all(b > a for a, b in itertools.pairwise(p)), f"not increasing: {p}"
            assert all(lo <= v <= hi for v, (lo, hi) in zip(p, bounds)), (p, bounds)


@pytest.mark.parametrize("name, preset", CASES)
def test_manual_changepoints_are_the_papers_scaled_inside_the_budget(name, preset):
    setting, budget = get_setting(name), BUDGETS[preset]
    manual = setting.manual_curriculum(budget)
    cps = manual.changepoints
    assert cps == [round(v * budget / PAPER_EPISODES) for v in setting.manual]
    assert 0 < cps[0] and cps[-1] < budget and all(b > a for a, b in itertools.pairwise(cps))
    assert manual.budget == budget
    assert [dict(st.params) for st in manual.stages] == [dict(p) for p in setting.stages]


def test_a_budget_too_small_for_the_setting_fails_before_any_work(tmp_path):
    from bocurriculum.errors import ConfigError

    cfg = load_config("smoke", overrides={"setting": "obstacles", "train": {"episodes": 3},
                                          "search": {"n_warmup": 5}})
    with pytest.raises(ConfigError, match="train.episodes = 3 is too small for setting"):
        Study(cfg, tmp_path / "study").open()
    assert not (tmp_path / "study").exists()


def test_the_harder_setting_reaches_turn_rate_09_and_p_02_in_training_and_testing():
    harder = get_setting("harder")
    assert harder.stages[-1] == {"turn_rate": 0.9, "obstacle_prob": 0.2}
    hard = get_set("x_hard").params
    assert max(k for k, _ in hard) == 0.9 and max(p for _, p in hard) == 0.2
    assert get_set("x_bucket5").params == ((0.9, 0.2),)


def test_paper_bo_on_a_setting_without_a_published_curriculum_fails_at_config():
    from bocurriculum.errors import ConfigError

    with pytest.raises(ConfigError, match="'paper-bo' needs a published BO curriculum.*harder"):
        load_config("gate", overrides={"setting": "harder"})
    cfg = load_config("gate", overrides={"setting": "harder",
                                         "study": {"schemes": ["default", "manual", "hard"]}})
    assert cfg.setting == "harder"
