"""The package's layers (scripts/layers.py): every import goes down, checked on the code."""

import importlib.util
import shutil
from pathlib import Path

ROOT = Path(__file__).parents[1]
_spec = importlib.util.spec_from_file_location("layers", ROOT / "scripts" / "layers.py")
layers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(layers)


def test_every_import_of_the_package_goes_down_its_layers():
    assert layers.violations(ROOT / "src") == []
    rooms = layers.rooms_of(ROOT / "src")
    assert {"search", "curriculum", "study", "stats"} <= set(rooms)
    assert ("study", "search") in layers.edges(ROOT / "src")


def test_an_upward_import_and_an_unlisted_room_are_caught(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(ROOT / "src" / "bocurriculum", src / "bocurriculum",
                    ignore=shutil.ignore_patterns("__pycache__", "*.toml"))
    # an import inside a function counts; one under TYPE_CHECKING does not
    stats = src / "bocurriculum" / "stats" / "paired.py"
    stats.write_text(stats.read_text() + "\n\ndef _up():\n"
                     "    from bocurriculum.study import pipeline  # noqa\n")
    seeds = src / "bocurriculum" / "seeds.py"
    seeds.write_text(seeds.read_text() + "\nfrom typing import TYPE_CHECKING\n"
                     "if TYPE_CHECKING:\n    from bocurriculum import config  # noqa\n")
    (src / "bocurriculum" / "extra.py").write_text("import bocurriculum.errors\n")
    got = layers.violations(src)
    assert len(got) == 2, got
    assert got[0] == "room 'extra' is in no layer of scripts/layers.py: add it to LAYERS"
    assert "bocurriculum/stats/paired.py:" in got[1] and "stats imports study" in got[1]
