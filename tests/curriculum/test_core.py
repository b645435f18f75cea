import pytest

from bocurriculum.curriculum import Curriculum, Stage
from bocurriculum.errors import ConfigError
from bocurriculum.families import get_setting
from bocurriculum.families.carracing import FAMILY as CR

BOTH = get_setting("both")


def test_paper_manual_curriculum_reads_as_table_ii():
    rows = BOTH.manual_curriculum().table()
    assert rows == [
        ("0-197", "[0.31, 0.05]"),
        ("198-395", "[0.41, 0.07]"),
        ("396-774", "[0.51, 0.09]"),
        ("775-1000", "[0.61, 0.11]"),
    ]


def test_stage_index_switches_exactly_at_changepoints():
    c = BOTH.curriculum([161, 418, 737])
    assert [c.stage_index(n) for n in (0, 160, 161, 417, 418, 736, 737, 5000)] == [
        0, 0, 1, 1, 2, 2, 3, 3]


@pytest.mark.parametrize(
    "cps, match",
    [
        ([400, 300, 900], r"strictly increasing within \(0, 1000\); got \[400, 300, 900\]"),
        ([100, 200, 1000], "strictly increasing"),
        ([0, 200, 300], "strictly increasing"),
        ([100, 200], "2 changepoints need 3 parameter sets; got 4"),
        ([100.5, 200, 300], "integers"),
    ],
)
def test_bad_changepoints_are_rejected_with_the_fix(cps, match):
    with pytest.raises(ConfigError, match=match):
        BOTH.curriculum(cps)


def test_unknown_or_out_of_range_parameters():
    # the form is the curriculum's to check, the names and ranges the env family's
    with pytest.raises(ConfigError, match="must be a finite number; got nan"):
        Curriculum.constant({"turn_rate": float("nan")}, 10)
    with pytest.raises(ConfigError, match="unknown env parameter 'friction'"):
        CR.check_curriculum(Curriculum.constant({"friction": 1.0}, 10))
    with pytest.raises(ConfigError, match=r"obstacle_prob must be in \[0.0, 1.0\]; got 1.5"):
        CR.check_curriculum(Curriculum.constant({"obstacle_prob": 1.5}, 10))
    with pytest.raises(ConfigError, match="unit"):
        Curriculum(Curriculum.constant({"turn_rate": 0.3}, 10).stages, 10, unit="epochs")


@pytest.mark.parametrize("suffix", [".json", ".toml"])
def test_round_trip_json_and_toml(tmp_path, suffix):
    c = BOTH.curriculum([161, 418, 737])
    path = tmp_path / f"c{suffix}"
    c.save(path)
    assert Curriculum.load(path) == c


def test_scaling_to_a_smaller_budget_keeps_fractions():
    c = BOTH.manual_curriculum(300)
    assert c.budget == 300 and c.changepoints == [59, 119, 232]
    assert BOTH.scaled_bounds(300) == [(45, 75), (99, 135), (219, 249)]
    assert BOTH.scaled_length_scales(300)[0] == pytest.approx(5.97)


def test_unknown_setting():
    with pytest.raises(ConfigError, match="setting must be one of"):
        get_setting("weather")


STAGES = [{"turn_rate": 0.31, "obstacle_prob": 0.05}, {"turn_rate": 0.61, "obstacle_prob": 0.11}]


@pytest.mark.parametrize("sampling", ["uniform", "box", "learning-progress", "plr"])
def test_drawn_curricula_round_trip_and_keep_sequences_unchanged(tmp_path, sampling):
    cur = Curriculum.drawn(STAGES, 400, sampling)
    assert cur.to_dict()["sampling"] == sampling and cur.changepoints == []
    cur.save(tmp_path / "c.json")
    assert Curriculum.load(tmp_path / "c.json") == cur
    assert cur.scaled(100) == Curriculum.drawn(STAGES, 100, sampling)
    assert all(sampling in r[0] or "box" in r[0] for r in cur.table())
    seq = Curriculum.from_changepoints([100], STAGES, 400)
    assert "sampling" not in seq.to_dict()  # files of sequences are as before


@pytest.mark.parametrize("build, match", [
    (lambda: Curriculum((Stage(0, STAGES[0]), Stage(5, STAGES[1])), 10, sampling="uniform"),
     r"with sampling 'uniform' every stage is drawn from episode 0 on.*got starts \[0, 5\]"),
    (lambda: Curriculum.drawn([STAGES[0], STAGES[0]], 10, "box"), "needs distinct stages"),
    (lambda: Curriculum.drawn(STAGES, 10, "shuffle"), "sampling must be one of"),
    (lambda: Curriculum.drawn(STAGES, 10, "sequence"), "use from_changepoints"),
    (lambda: Curriculum.from_dict({"budget": 5, "sampling": "uniform",
                                   "stages": [{"start": 0, "params": STAGES[0]},
                                              {"start": 2, "params": STAGES[1]}]}),
     "every start must be 0"),
])
def test_bad_drawn_curricula_are_refused(build, match):
    with pytest.raises(ConfigError, match=match):
        build()
