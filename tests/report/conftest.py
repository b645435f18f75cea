"""Fixtures of the report tests: one synthetic study, built once, and its report."""

from __future__ import annotations

from pathlib import Path

import pytest
from fake_study import make_study


@pytest.fixture(scope="session")
def study_dir(tmp_path_factory) -> Path:
    return make_study(tmp_path_factory.mktemp("study") / "run")


@pytest.fixture(scope="session")
def built(study_dir):
    from bocurriculum.report import build_report

    return build_report(study_dir, n_boot=2000, seed=0, track_seeds=(1,))
