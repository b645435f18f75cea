"""The schemes of the final comparison: what each one trains on, and how they are chosen
(``[study] schemes``, ``--schemes``). What they do in a real study is checked by
``test_pipeline.py`` (every scheme's episodes.csv)."""

import pytest

from bocurriculum.cli import _load, build_parser
from bocurriculum.config import DEFAULT_SCHEMES, SCHEME_LABELS, SCHEME_NAMES, load_config
from bocurriculum.errors import ConfigError
from bocurriculum.families import get_setting
from bocurriculum.study.schemes import SCHEMES, curriculum_lr, scheme_curriculum

CFG = load_config("quick")
SETTING = get_setting("both")
STAGES = [dict(s) for s in SETTING.stages]


def test_every_scheme_has_a_plain_report_name():
    assert list(SCHEMES) == list(SCHEME_NAMES) == list(SCHEME_LABELS)
    assert SCHEME_LABELS["random"] == "Random search"
    assert SCHEME_LABELS["uniform"] == "Domain randomization (stages)"
    assert SCHEME_LABELS["hard"] == "Hard only"
    assert SCHEME_LABELS["reverse"] == "Reversed curriculum"
    assert SCHEME_LABELS["syllabus-lp"] == "Syllabus: learning progress"
    assert SCHEME_LABELS["syllabus-plr"] == "Syllabus: PLR"


def test_scheme_curricula():
    manual = SETTING.manual_curriculum(400)
    box = load_config("quick", overrides={"search": {"space": "changepoints"}})
    cur = {n: scheme_curriculum(box, n, [70, 150, 300] if SCHEMES[n].searched else None)[0]
           for n in SCHEME_NAMES}
    assert [s.params for s in cur["hard"].stages] == [STAGES[-1]]
    assert cur["reverse"].changepoints == manual.changepoints
    assert [dict(s.params) for s in cur["reverse"].stages] == STAGES[::-1]
    assert cur["bo"] == cur["random"] == SETTING.curriculum([70, 150, 300], budget=400)
    for name, sampling in (("uniform", "uniform"), ("uniform-box", "box"),
                           ("syllabus-lp", "learning-progress"), ("syllabus-plr", "plr")):
        assert cur[name].sampling == sampling
        assert [dict(s.params) for s in cur[name].stages] == STAGES
    assert all(c.budget == CFG.train.episodes for c in cur.values())
    lrs = {n: scheme_curriculum(CFG, n, [70, 150, 300] if SCHEMES[n].searched else None)[1]
           for n in SCHEME_NAMES}
    assert lrs.pop("default") == CFG.ppo.learning_rate
    assert set(lrs.values()) == {curriculum_lr(CFG)}


def test_searched_schemes_need_a_point_and_the_others_refuse_one():
    with pytest.raises(ValueError, match="needs the point its search chose"):
        scheme_curriculum(CFG, "random")
    with pytest.raises(ValueError, match="takes no point"):
        scheme_curriculum(CFG, "hard", [70, 150, 300])
    with pytest.raises(ConfigError, match="scheme must be one of"):
        scheme_curriculum(CFG, "curriculum")


def test_schemes_from_config_and_cli_in_the_report_order():
    assert CFG.study.schemes == DEFAULT_SCHEMES
    cfg = load_config("quick", overrides={"study": {"schemes": ["hard", "bo", "default"]}})
    assert cfg.study.schemes == ("default", "bo", "hard")
    args = build_parser().parse_args(["run", "--schemes", "random, bo,uniform", "--dry-run"])
    assert _load(args).study.schemes == ("bo", "random", "uniform")
    # every scheme but the gate study's paper-bo (a fixed point the benchmark does not need)
    assert load_config("benchmark").study.schemes == tuple(n for n in SCHEME_NAMES
                                                          if n != "paper-bo")
    assert load_config("benchmark").train == load_config("quick").train  # the quick budget


@pytest.mark.parametrize("schemes, match", [
    (["bo", "lucky"], r"study.schemes: unknown scheme 'lucky'; choose from \['default'"),
    (["random", "default"], "'random' shares the warm-up and the journal of 'bo'"),
    (["bo", "bo"], "names a scheme twice"),
    ([], "must name at least one"),
    ("bo", "must be a list of strings"),
])
def test_bad_scheme_lists_name_the_key_the_rule_and_the_value(schemes, match):
    with pytest.raises(ConfigError, match=match):
        load_config("quick", overrides={"study": {"schemes": schemes}})


def test_schemes_are_not_part_of_a_study_s_identity():
    """Adding schemes to a finished study reuses its work: the stored identity is the same."""

    more = load_config("quick", overrides={"study": {"schemes": list(SCHEME_NAMES)}})
    assert more.identity() == CFG.identity()
    assert "study" not in CFG.identity()  # as identities written before [study]
