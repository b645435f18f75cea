"""CarRacing is one env family: outside its own modules (the env, ``bocurriculum/envs/``; its
declaration, ``families/carracing.py``; its report hook, ``report/carracing.py``) no module of
the package names its parameters or its metrics, so every other part works for any family."""

from __future__ import annotations

import re
from pathlib import Path

from bocurriculum.families.carracing import FAMILY

SRC = Path(__file__).resolve().parents[2] / "src" / "bocurriculum"
#: CarRacing's own modules: the env, its family declaration and its report hook.
OWN = (SRC / "envs", SRC / "families" / "carracing.py", SRC / "report" / "carracing.py")


def test_no_module_outside_carracings_own_names_its_parameters_or_metrics():
    names = {*FAMILY.param_names, *(m.name for m in FAMILY.metrics),
             *(m.summary_name for m in FAMILY.metrics if m.summary_name)}
    assert {"turn_rate", "obstacle_prob", "tiles_visited", "lap_rate"} <= names
    # compound names anywhere (turn_rate, tiles_visited...); plain words (steps, obstacles,
    # collisions) only where code names them, as a string
    compound = sorted(n for n in names if "_" in n)
    plain = sorted(n for n in names if "_" not in n)
    pattern = re.compile(r"\b(" + "|".join(compound) + r")\b|[\"'](" + "|".join(plain)
                         + r")[\"']")
    found = []
    for path in sorted(SRC.rglob("*.py")):
        if any(path.is_relative_to(own) for own in OWN):
            continue
        for i, line in enumerate(path.read_text().splitlines(), 1):
            if pattern.search(line):
                found.append(f"{path.relative_to(SRC)}:{i}: {line.strip()}")
    assert not found, "CarRacing's names outside its own modules:\n" + "\n".join(found)
    assert all(own.exists() for own in OWN), OWN  # moved: this test would check nothing
