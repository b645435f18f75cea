"""build_report on a synthetic study: every file written, tables present, PNGs valid, the
run-level verdicts follow the per-seed results."""

from __future__ import annotations

import base64
import re
import shutil

import matplotlib.image as mpimg
import numpy as np
import pytest
from fake_study import BEST_POINT, BEST_TRIAL, FINAL, N_TEST, make_study

from bocurriculum.errors import BocurriculumError
from bocurriculum.report import build_report, load_study
from bocurriculum.report.build import run_matrices, validation_curves

FIGURES = ("tracks", "training", "validation", "buckets", "bo_progress", "posterior",
           "profile", "sample_efficiency")
RUN_SECTION = "## Schemes compared over training seeds"


def _valid_png(path):
    assert path.exists() and path.stat().st_size > 1000
    image = mpimg.imread(path)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
    assert np.ptp(image[..., :3]) > 0  # not a blank canvas


def _section(md: str, heading: str) -> str:
    start = md.index(heading)
    end = md.find("\n## ", start + len(heading))
    return md[start:] if end < 0 else md[start:end]


def _row(section: str, label: str, table: int = 0) -> list[str]:
    """The cells of the row that starts with ``label`` in the section's ``table``-th table."""
    tables = [[ln for ln in block.splitlines() if ln.startswith("|")]
              for block in section.split("\n\n") if block.lstrip().startswith("|")]
    lines = [ln for ln in tables[table] if ln.startswith(f"| {label} |")]
    assert len(lines) == 1, (label, lines)
    return [c.strip() for c in lines[0].strip("|").split("|")]


def test_build_report_writes_everything(study_dir, built):
    assert {f"figures/{n}.png" for n in FIGURES} | {"report.md", "report.html"} <= set(built)
    for key, path in built.items():
        assert path == study_dir / key
    for name in FIGURES:
        _valid_png(built[f"figures/{name}.png"])
    md = built["report.md"].read_text()
    headings = ["## What ran", RUN_SECTION, "## Table I: test results", "## Table II: curricula",
                "## Paired differences between one network per scheme",
                "### Does the paper's ordering hold?", "## Search and confirmation trials",
                "## Figures"]
    positions = [md.index(h) for h in headings]
    assert positions == sorted(positions)  # in this order
    assert "| BO curriculum | Hard | paper | 500 | 696 ± 113 |" in md  # Table I with the paper
    # Table I pools the episodes of every seed's agent
    assert f"| BO curriculum | Hard | this run | {N_TEST * len(FINAL)} |" in md
    assert "| [0.31, 0.05] | 0-23 | 0-20 | 0-197 | 0-160 |" in md  # Table II
    assert re.search(r"\| Hard \| BO curriculum − Manual curriculum \| 40 \| \+\d", md)
    assert "Level 5 [0.71, 0.13]" in md  # per-bucket differences
    # every trial, failed and confirmation ones too, with their seeds
    assert "| 4 | bo | [20, 45, 90] | 0 | – | failed |" in md
    assert "| 1 | warmup | [19, 40, 88] | 0,1 | 310.0 ± 10.0 | done |" in md
    assert re.search(rf"\| {BEST_TRIAL} \| confirm \| \[21, 50, 92\] \| 2 \| 395.0 .*chosen \|", md)
    assert "Chosen: [21, 50, 92]" in md and "best confirmed mean" in md
    for name in FIGURES:
        assert f"](figures/{name}.png)" in md
    assert "| baselines | 23 | 0:00:23 |" in md  # timings
    assert "| BO curriculum | bo/seed_03 |" in md  # runs: the first final seed


CARRACING_ONLY = ("Banerjee et al.", "Table II", "(paper)", "paper's ordering", "track",
                  "kappa", "κ", "Figure 1", "Figure 2", "Figure 3")
"""What only CarRacing's report hook puts in a report: the paper, its tables' and figures'
names and columns, its ordering, a racing domain's words and symbols."""


def test_carracing_s_report_keeps_the_paper_and_its_words(built):
    md = built["report.md"].read_text()
    for said in CARRACING_ONLY:
        assert said in md or said == "kappa", said  # κ, the symbol, in its captions
    assert "Reference: Banerjee et al. (2023), Bayesian optimization of curricula" in md
    assert "| ψ | Manual range (this run) | BO range (this run) | Manual range (paper) |" in md
    assert "(ψ = [κ, p])" in md and "tested on the same tracks" in md


def test_a_family_without_a_report_hook_gets_a_report_in_its_own_words(study_dir, tmp_path):
    import json
    from pathlib import Path

    root = shutil.copytree(study_dir, tmp_path / "plain")
    meta = json.loads((root / "study.json").read_text())
    meta["config"]["env"]["family"] = f"{Path(__file__).with_name('plain_family.py')}:FAMILY"
    (root / "study.json").write_text(json.dumps(meta))
    md = build_report(root, n_boot=200, track_seeds=(1,))["report.md"].read_text()
    assert "env family: plain (a family without a report hook)" in md
    for absent in CARRACING_ONLY:
        assert absent not in md, absent
    # the family's parameters by their names and descriptions, in captions as well
    assert ("parameters ψ = [turn_rate, obstacle_prob] (turn_rate: the turn_rate knob; "
            "obstacle_prob: the obstacle_prob knob)") in md
    assert "(ψ = [turn_rate, obstacle_prob])" in md
    assert "tested on the same test episodes" in md
    # this run's curricula, no paper's columns; no ordering section; its own results table
    curricula = _section(md, "## Curricula")
    assert "| ψ | Manual range | BO range |" in curricula and "paper" not in curricula
    assert "## Test results" in md and "## Table I" not in md
    assert "Does the" not in md and "ordering" not in md
    assert "![Training return](figures/training.png)" in md
    assert "*Training return per episode of the first final seed's run" in md
    assert "figures/tracks.png" not in md  # Figure 1 is CarRacing's


def test_one_network_table_is_labelled_as_a_claim_about_networks(built):
    md = built["report.md"].read_text()
    paired = _section(md, "## Paired differences between one network per scheme")
    assert "not the curricula" in paired
    assert "BO ≥ manual > default holds for these networks" in paired
    assert "a claim about these networks, not about curricula" in paired


def test_run_level_tables_give_aggregates_then_the_paired_family(built, study_dir, tmp_path):
    section = _section(built["report.md"].read_text(), RUN_SECTION)
    for label in ("PPO-Default", "Manual curriculum", "BO curriculum"):
        cells = _row(section, label)  # each scheme on its own: seeds, mean, IQM
        assert cells[1] == str(len(FINAL)) and len(cells) == 4
        assert all(re.fullmatch(r"-?[\d.]+ \[-?[\d.]+, -?[\d.]+\]", c) for c in cells[2:])
    # the primary BO - manual alone, BO - PPO-Default Holm-adjusted; 3 seeds give the median
    # no distribution-free verdict, however clearly BO won every seed
    primary = _row(section, "BO curriculum − Manual curriculum", table=1)
    assert primary[1:3] == ["primary", str(len(FINAL))] and primary[4] == "75.0%"
    assert primary[8] == "1.00 [0.29, 1.00]"  # every seed won: Clopper-Pearson of 3 of 3
    assert primary[-1] == "not resolved (3 seeds give a distribution-free interval of only 75.0% coverage)"
    other = _row(section, "BO curriculum − PPO-Default", table=1)
    assert other[1] == "Holm-adjusted over 1" and other[7] == "0.25"  # sign test: 2 / 2^3
    assert "**Primary comparison**, BO curriculum − Manual curriculum" in section
    # the mean (Student's t) resolves them; the other comparison is judged on its Holm p
    study_dir = shutil.copytree(study_dir, tmp_path / study_dir.name)  # the fixture's stays
    mean = _section(build_report(study_dir, n_boot=200, track_seeds=(), estimand="mean")[
        "report.md"].read_text(), RUN_SECTION)
    primary = _row(mean, "BO curriculum − Manual curriculum", table=1)
    diff = re.fullmatch(r"(-?[\d.]+) \[(-?[\d.]+), (-?[\d.]+)\]", primary[3])
    assert diff and 0 < float(diff[2]) < float(diff[1]) < float(diff[3])
    assert primary[-1] == "higher"
    other = _row(mean, "BO curriculum − PPO-Default", table=1)
    assert float(other[7]) < 0.05 and other[-1] == "higher"
    # another primary, named when the report is rebuilt
    swapped = _section(build_report(study_dir, n_boot=200, track_seeds=(),
                                    primary=["manual", "default"])["report.md"].read_text(),
                       RUN_SECTION)
    assert _row(swapped, "Manual curriculum − PPO-Default", table=1)[1] == "primary"
    assert _row(swapped, "BO curriculum − Manual curriculum", table=1)[1] == "Holm-adjusted over 2"
    assert "![Performance profile](figures/profile.png)" in section
    assert "![Sample efficiency](figures/sample_efficiency.png)" in section


def test_run_level_table_is_not_resolved_when_the_seeds_overlap(tmp_path):
    root = make_study(tmp_path / "overlap", layout="overlapping")
    out = build_report(root, n_boot=300, track_seeds=(), estimand="mean")
    md = out["report.md"].read_text()
    section = _section(md, RUN_SECTION)
    for label in ("PPO-Default", "Manual curriculum"):
        cells = _row(section, f"BO curriculum − {label}", table=1)
        assert cells[-1].startswith("not resolved")
        lo, hi = (float(v) for v in re.search(r"\[(-?[\d.]+), (-?[\d.]+)\]", cells[3]).groups())
        assert lo < 0 < hi
    assert "| higher |" not in section
    # The first seed's networks are still ordered: the two claims differ, and both are said.
    assert "BO ≥ manual > default holds for these networks" in md
    for name in ("profile", "sample_efficiency"):
        _valid_png(out[f"figures/{name}.png"])


def test_html_is_self_contained_with_the_same_content(built):
    html = built["report.html"].read_text()
    assert html.startswith("<!DOCTYPE html>") and "<style>" in html
    images = re.findall(r'<img src="data:image/png;base64,([^"]+)"', html)
    assert len(images) == len(FIGURES)
    assert all(base64.b64decode(i)[:8] == b"\x89PNG\r\n\x1a\n" for i in images)
    assert "figures/" not in html  # no links to files outside the page
    for text in ("Table I: test results", "696 ± 113", "Schemes compared over training seeds",
                 "BO ≥ manual &gt; default holds for these networks"):
        assert text in html
    # the report's Markdown is rendered, not shown: no bold or code marks left in the text
    md = built["report.md"].read_text()
    assert "**" in md and "`" in md
    text = re.sub(r"<[^>]+>", "", re.sub(r'src="data:[^"]+"', "", html))
    assert "**" not in text and "`" not in text
    assert "<strong>" in html and "<code>" in html


def test_the_html_renders_the_markdown_the_report_uses():
    from bocurriculum.report.build import _Para, render_html
    from bocurriculum.report.tables import Table

    page = render_html([
        _Para("**Verdict**: *not resolved* for `bo − manual`, see [search.md](search.md); "
              "sd <= 80.7 & p < 0.05 <script>x</script>"),
        Table(("Scheme", "**Δ**"), (("`bo`", "*+46.8*"),), "Caption with `code`")], "t")
    assert ("<p><strong>Verdict</strong>: <em>not resolved</em> for <code>bo − manual</code>, "
            'see <a href="search.md">search.md</a>; sd &lt;= 80.7 &amp; p &lt; 0.05 '
            "&lt;script&gt;x&lt;/script&gt;</p>") in page
    assert "<th><strong>Δ</strong></th>" in page and "<td><code>bo</code></td>" in page
    assert "<td><em>+46.8</em></td>" in page
    assert "<caption>Caption with <code>code</code></caption>" in page


def test_report_is_deterministic(study_dir, built, tmp_path):
    copy = shutil.copytree(study_dir, tmp_path / study_dir.name)
    again = build_report(copy, n_boot=2000, seed=0, track_seeds=())
    before = built["report.md"].read_text().split("## Figures")[0]
    assert again["report.md"].read_text().split("## Figures")[0] == before


def test_missing_bo_is_tolerated(tmp_path):
    root = make_study(tmp_path / "nobo", bo=False)
    out = build_report(root, n_boot=200, track_seeds=())
    assert {"figures/training.png", "figures/validation.png", "figures/buckets.png"} <= set(out)
    assert not {"figures/bo_progress.png", "figures/posterior.png", "figures/tracks.png",
                "figures/profile.png", "figures/sample_efficiency.png"} & set(out)
    md = out["report.md"].read_text()
    assert "No BO trials yet." in md
    assert "cannot be checked" in md  # no BO results: the ordering is not claimed
    assert "Not enough per-seed test results yet" in _section(md, RUN_SECTION)
    assert "## Missing pieces" in md and "BO search has not run" in md
    assert "no bo training runs (runs/bo/seed_*)" in md
    assert "| [0.31, 0.05] | 0-23 | – | 0-197 | 0-160 |" in md
    _valid_png(out["figures/training.png"])


def test_only_training_runs_is_tolerated(tmp_path):
    root = make_study(tmp_path / "early", bo=False, evaluation=False)
    out = build_report(root, n_boot=200, track_seeds=())
    md = out["report.md"].read_text()
    assert "No evaluation results yet" in md and "figures/buckets.png" not in out
    assert "Not enough per-seed test results yet" in md
    assert out["report.html"].exists()


def test_video_is_embedded_when_present(tmp_path):
    root = make_study(tmp_path / "video", bo=False, evaluation=True)
    gif = b"GIF89a\x01\x00\x01\x00\x80\x00\x00\x00\x00\x00\xff\xff\xff!\xf9\x04\x00\x00\x00" \
          b"\x00\x00,\x00\x00\x00\x00\x01\x00\x01\x00\x00\x02\x02D\x01\x00;"
    (root / "eval" / "bo_hard.gif").write_bytes(gif)
    out = build_report(root, n_boot=100, track_seeds=())
    assert out["eval/bo_hard.gif"] == root / "eval" / "bo_hard.gif"
    assert "](eval/bo_hard.gif)\n\n*The BO agent on a hard test track.*" in out["report.md"].read_text()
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
    assert {sc: sorted(v) for sc, v in study.seed_runs.items()} == {
        sc: list(FINAL) for sc in ("default", "manual", "bo")}
    for scheme, run in study.runs.items():  # runs: the first seed of each scheme
        assert run.path == study_dir / "runs" / scheme / f"seed_{FINAL[0]:02d}"
    assert study.runs["bo"].curriculum.changepoints == list(BEST_POINT)
    assert [t.id for t in study.trials] == [1, 2, 3, 4, 5, 6, 7]
    assert [t.phase for t in study.trials].count("confirm") == 2
    assert study.trials[0].seeds == (0, 1)
    assert study.best.trial == BEST_TRIAL and study.best.point == tuple(BEST_POINT)
    assert [p.dims for p in study.posterior.pairs] == [(0, 1), (0, 2), (1, 2)]
    assert study.posterior.X is not None and study.posterior.y is not None
    # per seed, one network, pooled
    assert sorted(study.eval_runs[("bo", "hard")]) == list(FINAL)
    assert study.eval_episodes[("bo", "hard")] == study.eval_runs[("bo", "hard")][FINAL[0]]
    assert len(study.eval_episodes[("bo", "hard")]) == N_TEST
    assert study.eval_summary["bo"]["hard"]["episodes"] == N_TEST * len(FINAL)
    assert study.notes == ()  # nothing missing


def test_run_matrices_and_curves_are_paired_per_seed(study_dir):
    study = load_study(study_dir)
    data = run_matrices(study, "hard")
    assert set(data) == {"default", "manual", "bo"}
    assert all(m.shape == (len(FINAL), N_TEST) for m in data.values())
    # column j is the same test episode for every (scheme, seed): seed order and track order
    seeds = sorted(r.seed for r in study.eval_runs[("bo", "hard")][FINAL[0]])
    by = {r.seed: r.episode_return for r in study.eval_runs[("manual", "hard")][FINAL[1]]}
    np.testing.assert_allclose(data["manual"][1], [by[s] for s in seeds])
    curves = validation_curves(study)
    x, values = curves["bo"]
    assert values.shape == (len(FINAL), len(x)) and x[0] == 10 and x[-1] == 120
