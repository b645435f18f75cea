"""Property tests of ``Curriculum`` over its whole input range: valid curricula round-trip
through dicts, JSON and TOML; invalid ones raise ``ConfigError`` naming the field."""

import itertools
import json
import math
import re

import pytest
import tomli_w
import tomllib
from hypothesis import given, settings
from hypothesis import strategies as st

from bocurriculum.curriculum import Curriculum, Stage
from bocurriculum.curriculum.core import UNITS
from bocurriculum.envs.params import PARAM_RANGES
from bocurriculum.errors import ConfigError
from bocurriculum.families.carracing import FAMILY as CR

NAMES = sorted(PARAM_RANGES)
MAX_BUDGET = 10**12  # well inside TOML's 64-bit integers


def values(name):
    lo, hi = PARAM_RANGES[name]
    return st.one_of(st.floats(lo, hi), st.sampled_from([lo, hi]),
                     st.integers(math.ceil(lo), math.floor(hi)))


@st.composite
def curricula(draw):
    """Any valid (budget, starts, params, unit)."""
    budget = draw(st.one_of(st.integers(1, 2_000), st.integers(1, MAX_BUDGET)))
    cps = draw(st.lists(st.integers(1, max(1, budget - 1)), max_size=6, unique=True))
    cps = sorted(c for c in cps if c < budget)
    names = draw(st.lists(st.sampled_from(NAMES), min_size=1, unique=True))
    params = [{n: draw(values(n)) for n in names} for _ in range(len(cps) + 1)]
    unit = draw(st.sampled_from(UNITS))
    return budget, [0, *cps], params, unit


def build(budget, starts, params, unit):
    return Curriculum(tuple(Stage(s, p) for s, p in zip(starts, params)), budget, unit)


@settings(max_examples=150, deadline=None)
@given(curricula())
def test_valid_curricula_round_trip_through_dict_json_and_toml(spec):
    budget, starts, params, unit = spec
    c = build(*spec)
    assert c.budget == budget and c.unit == unit and c.changepoints == starts[1:]
    assert [dict(s.params) for s in c.stages] == [{k: float(v) for k, v in p.items()}
                                                  for p in params]
    assert all(type(v) is float for s in c.stages for v in s.params.values())
    d = c.to_dict()
    assert Curriculum.from_dict(d) == c
    assert Curriculum.from_dict(json.loads(c.to_json())) == c
    assert Curriculum.from_dict(tomllib.loads(tomli_w.dumps(d))) == c
    assert Curriculum.from_changepoints(starts[1:], params, budget, unit) == c
    # The stage in force: the last one started.
    for count in {0, *starts, *(s - 1 for s in starts[1:]), budget, budget + 7}:
        i = max(k for k, s in enumerate(starts) if s <= count)
        assert c.stage_index(count) == i
        assert c.params_at(count) == dict(c.stages[i].params)
    assert c.scaled(budget) == c
    rows = c.table()
    assert len(rows) == len(starts) and rows[0][0].startswith("0-")
    assert rows[-1][0] == f"{starts[-1]}-{budget}"


@settings(max_examples=60, deadline=None)
@given(curricula(), st.integers(1, 10**6))
def test_scaling_gives_a_valid_curriculum_or_names_the_changepoints(spec, budget):
    c = build(*spec)
    # Where the scaled starts are valid (0 first, strictly increasing, inside the budget),
    # scaling must succeed; computed here independently of Curriculum.
    starts = [0] + [round(t * budget / c.budget) for t in c.changepoints]
    valid = all(b > a for a, b in itertools.pairwise(starts)) and starts[-1] < budget
    try:
        s = c.scaled(budget)
    except ConfigError as err:
        assert not valid, f"scaling to {budget} should give starts {starts}: {err}"
        assert "changepoints must be strictly increasing" in str(err)
        return
    assert s.budget == budget and len(s.stages) == len(c.stages)
    assert [x.params for x in s.stages] == [x.params for x in c.stages]
    for new, old in zip(s.changepoints, c.changepoints):
        assert new == round(old * budget / c.budget)


NOT_NUMBERS = st.one_of(st.text(max_size=3), st.booleans(), st.none(),
                        st.lists(st.floats(0.1, 0.2), max_size=2))


@st.composite
def broken(draw):
    """A valid curriculum's dict with one field broken: (data, field named in the error)."""
    budget, starts, params, unit = draw(curricula())
    d = build(budget, starts, params, unit).to_dict()
    kind = draw(st.sampled_from([
        "unit", "budget", "budget_type", "no_stages", "first_start", "order", "beyond",
        "start_type", "unknown_param", "range", "param_type", "nan", "empty_params",
        "keys_differ", "missing", "extra_key", "stage_keys", "stages_type",
    ]))
    stages = d["stages"]
    i = draw(st.integers(0, len(stages) - 1))
    name = draw(st.sampled_from(sorted(stages[i]["params"])))
    lo, hi = PARAM_RANGES[name]
    if kind == "unit":
        d["unit"] = draw(st.text(max_size=8).filter(lambda u: u not in UNITS))
        return d, "unit must be one of"
    if kind == "budget":
        d["budget"] = draw(st.integers(-10, 0))
        return d, "budget must be a positive integer"
    if kind == "budget_type":
        d["budget"] = draw(st.one_of(st.floats(0.01, 1e6).filter(lambda x: not x.is_integer()),
                                     st.text(max_size=3), st.booleans(), st.none()))
        return d, "budget must be"
    if kind == "no_stages":
        d["stages"] = []
        return d, "non-empty sequence of stages"
    if kind == "first_start":
        stages[0]["start"] = draw(st.integers(-10**6, 10**6).filter(lambda s: s != 0))
        return d, "the first stage must start at 0"
    if kind == "order":
        if len(stages) < 2:
            stages.append({"start": 0, "params": dict(stages[0]["params"])})
        j = draw(st.integers(1, len(stages) - 1))
        stages[j]["start"] = stages[j - 1]["start"] - draw(st.integers(0, 3))
        return d, "changepoints must be strictly increasing"
    if kind == "beyond":
        stages.append({"start": d["budget"] + draw(st.integers(0, 5)),
                       "params": dict(stages[0]["params"])})
        return d, rf"changepoints must be strictly increasing within \(0, {d['budget']}\)"
    if kind == "start_type":
        bad = draw(st.one_of(st.floats(0.01, 1e6).filter(lambda x: not x.is_integer()),
                             st.text(max_size=3), st.booleans(), st.none(),
                             st.sampled_from([math.inf, math.nan])))
        stages[i]["start"] = bad
        return d, f"stage {i} start must be an integer"
    if kind == "unknown_param":
        for s in stages:
            s["params"]["friction"] = 0.5
        return d, "unknown env parameter 'friction'"
    if kind == "range":
        stages[i]["params"][name] = draw(st.one_of(
            st.floats(hi, 1e300, exclude_min=True), st.floats(-1e300, lo, exclude_max=True),
            st.sampled_from([math.inf, -math.inf])))
        return d, rf"stage {i} psi\.{name} must be (in \[{lo}, {hi}\]|a finite number)"
    if kind == "param_type":
        stages[i]["params"][name] = draw(NOT_NUMBERS)
        return d, rf"stage {i} psi\.{name} must be a finite number"
    if kind == "nan":
        stages[i]["params"][name] = math.nan
        return d, rf"stage {i} psi\.{name} must be a finite number"
    if kind == "empty_params":
        stages[i]["params"] = draw(st.sampled_from([{}, [], None, "turn_rate", 0.3]))
        return d, f"stage {i} psi must be a non-empty mapping"
    if kind == "keys_differ":
        if len(stages) < 2:
            d["budget"] = max(d["budget"], 2)
            stages.append({"start": 1, "params": {}})
        other = next(n for n in NAMES if n != name)
        stages[0]["params"] = {name: lo}
        stages[-1]["params"] = {other: PARAM_RANGES[other][0]}
        return d, "every stage must set the same env parameters"
    if kind == "missing":
        del d[draw(st.sampled_from(["budget", "stages"]))]
        return d, "a curriculum needs 'budget' and 'stages'"
    if kind == "extra_key":
        d[draw(st.sampled_from(["changepoints", "Budget", "seed"]))] = 1
        return d, "unknown curriculum key"
    if kind == "stage_keys":
        if draw(st.booleans()):
            del stages[i][draw(st.sampled_from(["start", "params"]))]
        else:
            stages[i]["end"] = 5
        return d, f"stage {i} must have exactly the keys 'start' and 'params'"
    d["stages"] = draw(st.sampled_from(["0:0.3", {"start": 0}, 5, None]))
    return d, "stages must be a list"


def _load_for_carracing(data):
    """A curriculum as a CarRacing run takes it: its form (Curriculum), then its parameters'
    names and ranges (the family)."""
    CR.check_curriculum(Curriculum.from_dict(data))


@settings(max_examples=250, deadline=None)
@given(broken())
def test_invalid_curricula_raise_config_error_naming_the_field(case):
    data, match = case
    with pytest.raises(ConfigError, match=match):
        _load_for_carracing(data)


@settings(max_examples=40, deadline=None)
@given(broken())
def test_invalid_curricula_are_refused_from_json_and_toml_too(case):
    data, match = case
    text = json.dumps(data)  # NaN and inf are JSON extensions that Python reads back
    with pytest.raises(ConfigError, match=match):
        _load_for_carracing(json.loads(text))
    try:
        toml = tomli_w.dumps(data)
    except (TypeError, ValueError):  # None, mixed arrays: not expressible in TOML
        return
    with pytest.raises(ConfigError, match=match):
        _load_for_carracing(tomllib.loads(toml))


@pytest.mark.parametrize("data", [None, 5, "stages", [("budget", 10)]])
def test_non_mappings_are_refused(data):
    with pytest.raises(ConfigError, match=re.escape("a curriculum needs 'budget' and 'stages'")):
        Curriculum.from_dict(data)


def test_whole_floats_are_integers_but_fractions_are_not():
    c = Curriculum.from_dict({"budget": 10.0, "stages": [
        {"start": 0.0, "params": {"turn_rate": 0.3}}, {"start": 4.0, "params": {"turn_rate": 1}}]})
    assert c.budget == 10 and c.changepoints == [4] and type(c.changepoints[0]) is int
    with pytest.raises(ConfigError, match=r"stage 1 start must be an integer; got 4\.5"):
        Curriculum.from_dict({"budget": 10, "stages": [
            {"start": 0, "params": {"turn_rate": 0.3}},
            {"start": 4.5, "params": {"turn_rate": 1}}]})
