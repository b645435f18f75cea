"""build_report on a synthetic study: every file written, tables present, PNGs valid."""

from __future__ import annotations

import base64
import re
import shutil

import matplotlib.image as mpimg
import numpy as np
import pytest
from fake_study import make_study

from bocurriculum.errors import BocurriculumError
from bocurriculum.report import build_report, load_study

FIGURES = ("tracks", "training", "validation", "buckets", "bo_progress", "posterior")


def _valid_png(path):
    assert path.exists() and path.stat().st_size > 1000
    image = mpimg.imread(path)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
    assert np.ptp(image[..., :3]) > 0  # not a blank canvas


def test_build_report_writes_everything(study_dir, built):
    assert {f"figures/{n}.png" for n in FIGURES} | {"report.md", "report.html"} <= set(built)
    for key, path in built.items():
        assert path == study_dir / key
    for name in FIGURES:
        _valid_png(built[f"figures/{name}.png"])
    md = built["report.md"].read_text()
    for heading in ("## What ran", "## Table I: test results", "## Table II: curricula",
                    "## Paired differences between schemes", "## BO trials", "## Figures"):
        assert heading in md
    assert "| BO curriculum | Hard | paper | 500 | 696 ± 113 |" in md  # Table I with the paper
    assert "| [0.31, 0.05] | 0-23 | 0-20 | 0-197 | 0-160 |" in md  # Table II
    assert re.search(r"\| Hard \| BO curriculum − Manual curriculum \| 40 \| \+\d", md)
    assert "Level 5 [0.71, 0.13]" in md  # per-bucket differences
    assert "| 4 | bo | [20, 45, 90] | – | failed |" in md  # every trial, failed ones too
    assert "BO ≥ manual > default holds in this run" in md  # fake data: BO > manual > default
    for name in FIGURES:
        assert f"](figures/{name}.png)" in md
    assert "| default | 11 | 0:00:11 |" in md  # timings


def test_html_is_self_contained_with_the_same_content(built):
    html = built["report.html"].read_text()
    assert html.startswith("<!DOCTYPE html>") and "<style>" in html
    images = re.findall(r'<img src="data:image/png;base64,([^"]+)"', html)
    assert len(images) == len(FIGURES)
    assert all(base64.b64decode(i)[:8] == b"\x89PNG\r\n\x1a\n" for i in images)
    assert "figures/" not in html  # no links to files outside the page
    for text in ("Table I: test results", "696 ± 113", "BO ≥ manual &gt; default holds"):
        assert text in html


def test_report_is_deterministic(study_dir, built, tmp_path):
    copy = shutil.copytree(study_dir, tmp_path / study_dir.name)
    again = build_report(copy, n_boot=2000, seed=0, track_seeds=())
    before = built["report.md"].read_text().split("## Figures")[0]
    assert again["report.md"].read_text().split("## Figures")[0] == before


def test_missing_bo_is_tolerated(tmp_path):
    root = make_study(tmp_path / "nobo", bo=False)
    out = build_report(root, n_boot=200, track_seeds=())
    assert {"figures/training.png", "figures/validation.png", "figures/buckets.png"} <= set(out)
    assert not {"figures/bo_progress.png", "figures/posterior.png", "figures/tracks.png"} & set(out)
    md = out["report.md"].read_text()
    assert "No BO trials yet." in md
    assert "cannot be checked" in md  # no BO results: the ordering is not claimed
    assert "## Missing pieces" in md and "BO search has not run" in md
    assert "| [0.31, 0.05] | 0-23 | – | 0-197 | 0-160 |" in md
    _valid_png(out["figures/training.png"])


def test_only_training_runs_is_tolerated(tmp_path):
    root = make_study(tmp_path / "early", bo=False, evaluation=False)
    out = build_report(root, n_boot=200, track_seeds=())
    md = out["report.md"].read_text()
    assert "No evaluation results yet" in md and "figures/buckets.png" not in out
    assert out["report.html"].exists()


def test_video_is_embedded_when_present(tmp_path):
    root = make_study(tmp_path / "video", bo=False, evaluation=True)
    gif = b"GIF89a\x01\x00\x01\x00\x80\x00\x00\x00\x00\x00\xff\xff\xff!\xf9\x04\x00\x00\x00" \
          b"\x00\x00,\x00\x00\x00\x00\x01\x00\x01\x00\x00\x02\x02D\x01\x00;"
    (root / "eval" / "bo_hard.gif").write_bytes(gif)
    out = build_report(root, n_boot=100, track_seeds=())
    assert out["eval/bo_hard.gif"] == root / "eval" / "bo_hard.gif"
    assert "](eval/bo_hard.gif)" in out["report.md"].read_text()
    assert "data:image/gif;base64," in out["report.html"].read_text()


def test_not_a_study(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        build_report(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BocurriculumError, match="holds no study"):
        build_report(tmp_path / "empty")


def test_load_study_reads_the_pieces(study_dir):
    study = load_study(study_dir)
    assert study.setting == "both"
    assert set(study.runs) == {"default", "manual", "bo"}
    assert study.runs["bo"].curriculum.changepoints == [21, 50, 92]
    assert [t.id for t in study.trials] == [1, 2, 3, 4, 5]
    assert study.best["trial"] == 3
    assert {"mean_01", "std_12", "grid_01_i", "X", "y"} <= set(study.posterior)
    assert len(study.eval_episodes[("bo", "hard")]) == 40
