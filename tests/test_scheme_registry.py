"""The scheme registry (bocurriculum.schemes): each scheme declared once, and read from there
by the configuration, the study, the CLI and the report."""

import pytest

from bocurriculum import config, schemes
from bocurriculum.cli import build_parser
from bocurriculum.config import load_config
from bocurriculum.report import style
from bocurriculum.report.labels import SCHEME_LABELS
from bocurriculum.study.schemes import RECIPES, scheme_curriculum


def test_every_scheme_has_its_own_colour_and_marker():
    specs = list(schemes.SCHEMES.values())
    assert len({s.color for s in specs}) == len(specs)
    assert len({s.marker for s in specs}) == len(specs)


def test_the_config_the_report_and_the_cli_read_the_registry():
    assert config.SCHEME_NAMES == schemes.SCHEME_NAMES
    assert SCHEME_LABELS == {n: s.label for n, s in schemes.SCHEMES.items()}
    assert all(style.color(n) == s.color and style.marker(n) == s.marker
               for n, s in schemes.SCHEMES.items())
    train = next(a for a in build_parser()._subparsers._group_actions[0].choices["train"]._actions
                 if "--scheme" in a.option_strings)
    assert set(train.choices) == {n for n, s in schemes.SCHEMES.items() if not s.searched} | {
        "curriculum"}


def test_a_drawn_scheme_s_curriculum_follows_its_registry_sampling():
    cfg = load_config("smoke")
    for name, spec in schemes.SCHEMES.items():
        if spec.sampling == "sequence" or spec.searched:
            continue
        curriculum, _ = scheme_curriculum(cfg, name)
        assert curriculum.sampling == spec.sampling


def test_every_fixed_sequence_scheme_has_a_recipe():
    fixed = {n for n, s in schemes.SCHEMES.items() if s.sampling == "sequence" and not s.searched}
    assert fixed == {"default", *RECIPES}


def test_names_outside_the_registry_get_distinct_colours():
    got = style.colors(["bo", "mine", "theirs"])
    assert got["bo"] == schemes.SCHEMES["bo"].color
    assert got["mine"] != got["theirs"] and {got["mine"], got["theirs"]}.isdisjoint(
        s.color for s in schemes.SCHEMES.values())


@pytest.mark.parametrize("n", [3, len(schemes.SCHEMES)])
def test_legends_stay_inside_the_figure(n, tmp_path):
    fig, ax = style.new_axes()
    for name in schemes.SCHEME_NAMES[:n]:
        ax.plot([0, 1], [0, 1], color=style.color(name), label=style.label(name))
    leg = style.legend(ax)
    assert (leg in fig.legends) == (n > 5)  # many entries: below the plot, in columns
    fig.canvas.draw()
    box, page = leg.get_window_extent(), fig.bbox
    assert page.x0 <= box.x0 and box.x1 <= page.x1 and page.y0 <= box.y0 and box.y1 <= page.y1
    assert style.save_figure(fig, tmp_path / "f.png").stat().st_size > 0
