"""The report, `bocurriculum status` and the CLI's checks read a study's files through the same
classes (bocurriculum.artefacts), the files of earlier versions through their migrations: the
synthetic study's study.json and best.json are of such versions (no formats recorded)."""

from __future__ import annotations

import json
import shutil

import pytest
from fake_study import BEST_TRIAL

from bocurriculum.artefacts import SearchPick, StudyLayout, StudyMeta
from bocurriculum.errors import ConfigError
from bocurriculum.report import build_report, load_study


@pytest.fixture
def old_study(study_dir, tmp_path):
    """The synthetic study with the first version's best.json (no diagnostics, no space)."""
    root = shutil.copytree(study_dir, tmp_path / "old")
    lay = StudyLayout(root)
    best = json.loads(lay.best.read_text())
    lay.best.write_text(json.dumps({"trial": best["trial"], "point": best["point"],
                                    "objective": best["objective"], "run_dir": "trials/x"}))
    return root


def test_the_report_reads_an_old_study_through_its_migrations(old_study):
    assert "format" not in json.loads(StudyLayout(old_study).study_json.read_text())
    study = load_study(old_study)
    assert isinstance(study.best, SearchPick) and study.best.trial == BEST_TRIAL
    assert study.best.diagnostics is None and study.best.confirmed == ()
    assert study.reference == "bo"  # study.json from before study.reference: compared BO
    assert study.runs["bo"].summary.fingerprint == {}  # summaries from before fingerprints
    md = build_report(old_study, n_boot=200, track_seeds=(1,))["report.md"].read_text()
    assert "This search ran before the GP reported its diagnostics" in md
    assert f"chosen BO curriculum: trial {BEST_TRIAL}" in md


def test_status_reads_study_json_through_its_class(old_study):
    from bocurriculum.study.status import format_status, study_status

    st = study_status(old_study)
    assert st.reference == "bo"  # only the migration of study.json says so
    assert "(compared with BO curriculum)" in format_status(st)


def test_the_cli_check_reads_the_picks_through_their_class(old_study):
    from bocurriculum.cli import _check_study_dir

    _check_study_dir(old_study)  # every old file reads
    lay = StudyLayout(old_study)
    lay.best.write_text(json.dumps({"trial": 1, "objective": 2.0}))  # a dict, but no pick
    with pytest.raises(ConfigError, match=r"best.json \(the curriculum the search picked\) "
                                          r"does not hold what it should \(missing 'point'\)"):
        _check_study_dir(old_study)
    lay.best.unlink()
    meta = lay.read_meta()
    lay.write_meta(StudyMeta(config=meta.config, setting=meta.setting,
                             formats={"eval_summary": 1}))
    summary = json.loads(lay.eval_summary.read_text())
    summary["bo"]["7"] = []  # not an agent's summaries
    lay.eval_summary.write_text(json.dumps(summary))
    with pytest.raises(ConfigError, match="the summary of the final evaluation"):
        _check_study_dir(old_study)
