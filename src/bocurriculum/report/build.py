"""Builds ``report.md`` and a self-contained ``report.html`` (same content, images inlined)
from a study directory; figures go to ``STUDY/figures/``.

The report is one list of blocks (headings, paragraphs, tables, images) rendered twice, so the
Markdown and the HTML never disagree. Every statement in it is generated from the data.
"""

from __future__ import annotations

import base64
import html
import json
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bocurriculum import stats
from bocurriculum.errors import BocurriculumError
from bocurriculum.report import figures, signal, tables
from bocurriculum.report.labels import (
    SCHEME_LABELS,
    SCHEME_ORDER,
    family_of_report,
    report_words,
    set_roles,
)
from bocurriculum.report.study import StudyResults, load_run, load_study
from bocurriculum.training.prefixes import saving as prefix_saving
from bocurriculum.utils import write_text_atomic

TRACK_SEEDS = (1, 2, 3)
"""Track seeds of Figure 1 (not training, validation or test seeds)."""

_CSS = """
body { font-family: -apple-system, Segoe UI, Helvetica, Arial, sans-serif; max-width: 1100px;
       margin: 2em auto; padding: 0 1em; color: #222; line-height: 1.45; }
h1, h2, h3 { color: #111; } h2 { border-bottom: 1px solid #ddd; padding-bottom: .2em; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 4px 8px; text-align: left; }
th { background: #f2f2f2; } tr:nth-child(even) td { background: #fafafa; }
caption { caption-side: bottom; font-style: italic; font-size: 0.85em; text-align: left;
          padding-top: .4em; color: #555; }
figure { margin: 1.2em 0; } figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-style: italic; font-size: 0.9em; color: #555; }
.note { color: #8a5a00; }
"""


@dataclass(frozen=True)
class _Heading:
    level: int
    text: str


@dataclass(frozen=True)
class _Para:
    text: str


@dataclass(frozen=True)
class _List:
    items: tuple[str, ...]


@dataclass(frozen=True)
class _Image:
    path: Path
    rel: str
    caption: str
    alt: str


Block = _Heading | _Para | _List | _Image | tables.Table


def render_markdown(blocks: Sequence[Block]) -> str:
    """The blocks as Markdown (images referenced by their path relative to the study)."""
    out = []
    for b in blocks:
        if isinstance(b, _Heading):
            out.append("#" * b.level + " " + b.text)
        elif isinstance(b, _Para):
            out.append(b.text)
        elif isinstance(b, _List):
            out.append("\n".join(f"- {item}" for item in b.items))
        elif isinstance(b, _Image):
            out.append(f"![{b.alt}]({b.rel})\n\n*{b.caption}*")
        elif isinstance(b, tables.Table):
            out.append(b.to_markdown())
    return "\n\n".join(out) + "\n"


def _data_uri(path: Path) -> str:
    mime = {".png": "image/png", ".gif": "image/gif", ".jpg": "image/jpeg",
            ".jpeg": "image/jpeg"}.get(path.suffix.lower(), "application/octet-stream")
    return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}"


def render_html(blocks: Sequence[Block], title: str) -> str:
    """The blocks as one self-contained HTML page (images inlined as base64), their Markdown
    rendered by Python-Markdown (:func:`bocurriculum.report.tables.inline_html`)."""
    esc, inline = html.escape, tables.inline_html
    body = []
    for b in blocks:
        if isinstance(b, _Heading):
            body.append(f"<h{b.level}>{inline(b.text)}</h{b.level}>")
        elif isinstance(b, _Para):
            body.append(f"<p>{inline(b.text)}</p>")
        elif isinstance(b, _List):
            body.append("<ul>" + "".join(f"<li>{inline(i)}</li>" for i in b.items) + "</ul>")
        elif isinstance(b, _Image):
            body.append(f'<figure><img src="{_data_uri(b.path)}" alt="{esc(b.alt)}">'
                        f"<figcaption>{inline(b.caption)}</figcaption></figure>")
        elif isinstance(b, tables.Table):
            body.append(b.to_html())
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{esc(title)}</title><style>{_CSS}</style></head><body>\n"
            + "\n".join(body) + "\n</body></html>\n")


def _write_text(path: Path, text: str) -> Path:
    write_text_atomic(path, text)
    return path


def _summary_blocks(study: StudyResults) -> list[Block]:
    cfg = study.config
    train, search, ev, env = (study.section(k) for k in ("train", "search", "eval", "env"))
    family = study.family
    facts = [f"env family: {family.name} ({family.description}); parameters ψ = "
             f"[{', '.join(family.param_names)}]" if family.description else
             f"env family: {family.name}; parameters ψ = [{', '.join(family.param_names)}]"]
    if getattr(family.report_hook(), "symbols", None) is None:  # ψ in the family's own names
        described = [f"{p.name}: {p.description}" for p in family.params if p.description]
        if described:
            facts[0] += " (" + "; ".join(described) + ")"
    facts.append(f"setting: {study.setting}")
    if cfg.get("preset"):
        facts.append(f"preset: {cfg['preset']}")
    if train.get("episodes"):
        facts.append(f"training budget: {train['episodes']} episodes per run"
                     + (f" ({train.get('n_envs')} parallel envs)" if train.get("n_envs") else ""))
    if env.get("obs_type"):
        facts.append(f"observations: {env['obs_type']}")
    if search and (study.trials or "bo" in study.seed_runs):
        facts.append(f"search planned: {search.get('n_warmup')} warm-up + {search.get('n_trials')} "
                     f"BO trials in the {search.get('space', 'changepoints')} space, objective "
                     f"{search.get('objective')}")
    elif search:
        facts.append("search: none (fixed schemes only)")
    if ev:
        facts.append(f"test episodes: {ev.get('test_episodes')} per set, "
                     f"{ev.get('bucket_episodes')} per difficulty level, policy "
                     f"{ev.get('policy_mode')}")
    runs, held, forked = prefix_saving(study.root)
    if runs:
        facts.append(f"shared training prefixes: {forked:,} of the {held:,} episodes its {runs} "
                     f"runs hold ({forked / max(held, 1):.1%}) were forked from another run's "
                     "checkpoint, not trained again (train.share_prefixes; the numbers are "
                     "the same either way)")
    done = sum(t.status == "done" for t in study.trials)
    failed = sum(t.status == "failed" for t in study.trials)
    if study.trials:
        facts.append(f"trials in the journal: {len(study.trials)} ({done} done, {failed} failed)")
    if study.best is not None:
        objective = study.best.objective
        facts.append(f"chosen BO curriculum: trial {study.best.trial}, changepoints "
                     f"{list(study.best.point)}, objective "
                     f"{float('nan') if objective is None else float(objective):.1f}")
    blocks: list[Block] = [_Heading(2, "What ran"), _List(tuple(facts))]
    if study.runs:
        blocks.append(tables.runs_table(study.runs, study.score_words))
    if study.timings:
        text = "Wall-clock time per step"
        if study.busy:
            text += (" (training slots busy: the time the step's training runs were in flight "
                     "over the slots it had x its wall time)")
        blocks += [_Para(text + ":"),
                   tables.timings_table(study.timings, study.busy, study.beside)]
    return blocks


RUN_BOOT_MAX = 2000
"""Resamples of the run-level statistics' bootstrap intervals."""


def run_matrices(study: StudyResults, label: str) -> dict[str, np.ndarray]:
    """``{scheme: (n_seeds, n_episodes)}`` test scores of ``label`` (e.g. ``"hard"``): each
    episode's return, or its metric of ``study.score``, over the episodes every (scheme,
    seed) agent met, in track-seed order (paired columns)."""
    per = {sc: study.eval_runs[(sc, label)] for sc in SCHEME_ORDER
           if (sc, label) in study.eval_runs}
    common = None
    for seeds in per.values():
        for results in seeds.values():
            keys = {r.seed for r in results}
            common = keys if common is None else common & keys
    if not common:
        return {}
    cols = sorted(common)
    value = study.episode_scorer()
    out = {}
    for sc, seeds in per.items():
        rows = []
        for sd in sorted(seeds):
            by = {r.seed: value(r) for r in seeds[sd]}
            rows.append([by[c] for c in cols])
        out[sc] = np.asarray(rows, dtype=float)
    return out


def validation_curves(study: StudyResults) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``{scheme: (episode, (n_seeds, n_points) validation score)}`` of the final runs (the
    validations' mean return, or mean of the metric of ``study.score``)."""
    key = study.score.key
    out = {}
    for sc in SCHEME_ORDER:
        runs = [r for _, r in sorted(study.seed_runs.get(sc, {}).items())
                if len(r.evaluations.get(key, ())) > 0]
        if not runs:
            continue
        n = min(len(r.evaluations[key]) for r in runs)
        x = np.asarray(runs[0].evaluations["episode"][:n], dtype=float)
        out[sc] = (x, np.stack([r.evaluations[key][:n] for r in runs]))
    return out


def seed_scores(study: StudyResults, label: str) -> dict[str, dict[int, float]]:
    """``{scheme: {seed: run score}}``: each (scheme, seed) agent's mean test score over the
    ``label`` episodes every agent met (the columns of :func:`run_matrices`)."""
    data = run_matrices(study, label)
    return {sc: {int(sd): float(row.mean()) for sd, row in
                 zip(sorted(study.eval_runs[(sc, label)]), data[sc], strict=True)}
            for sc in data}


def comparison_pairs(schemes: Sequence[str], ref: str, primary: tuple[str, str] | None
                     ) -> list[tuple[str, str]]:
    """The report's family of paired comparisons: the primary one, then the reference
    against every other scheme (a pair already in the family either way round is not
    repeated)."""
    pairs: list[tuple[str, str]] = [primary] if primary else []
    for sc in schemes:
        if sc != ref and (ref, sc) not in pairs and (sc, ref) not in pairs:
            pairs.append((ref, sc))
    return pairs


def primary_of(study: StudyResults, ref: str, primary: Sequence[str] | None = None
               ) -> tuple[str, str] | None:
    """The study's primary comparison: ``primary`` (the caller's), else the study's own
    (``study.json``'s ``primary``), else ``bo`` - ``manual`` when both were tested, else the
    reference against the first other scheme tested."""
    chosen = tuple(primary or study.primary or ())
    if len(chosen) == 2:
        return (str(chosen[0]), str(chosen[1]))
    tested = [sc for sc in SCHEME_ORDER if any(k == (sc, "hard") for k in study.eval_runs)]
    if "bo" in tested and "manual" in tested:
        return ("bo", "manual")
    others = [sc for sc in tested if sc != ref]
    return (ref, others[0]) if others and ref in tested else None


def _label(sc: str) -> str:
    return SCHEME_LABELS.get(sc, sc)


def _paired_blocks(study: StudyResults, label: str, ref: str,
                   primary: tuple[str, str] | None, estimand: str) -> list[Block]:
    """The study's family of paired comparisons (:func:`bocurriculum.stats.compare_family`):
    the primary one unadjusted, every other Holm-adjusted; and the per-seed run scores."""
    from bocurriculum.stats import compare_family

    scores = seed_scores(study, label)
    if ref not in scores or len(scores) < 2:
        return []
    family = compare_family(scores, comparison_pairs(list(scores), ref, primary),
                            primary, estimand=estimand)
    n_rest = sum(1 for *_, first in family if not first)
    rounds = _rounds_blocks(study, scores, primary, estimand)
    sequential = rounds[1] if rounds else None
    cells, lines = [], []
    for a, b, c, first in family:
        if first and sequential is not None:  # judged by the rule of its rounds
            look = sequential.looks[-1]
            verdict = sequential.verdict
            cells.append((f"{_label(a)} − {_label(b)}",
                          f"primary, {len(sequential.looks)} of {len(study.rounds)} rounds",
                          str(look.n), f"{look.estimate:.1f} [{look.low:.1f}, {look.high:.1f}]",
                          "repeated 95%", f"{c.mean_difference:.1f}", "", "",
                          _improvement(c, study.score),
                          "" if c.correlation is None else f"{c.correlation:.2f}", verdict))
            lines.append(f"**Primary comparison**, {_label(a)} − {_label(b)}: **{verdict}** "
                         f"(group-sequential over the rounds below: paired {c.estimand} "
                         f"difference at {look.n} seeds {look.estimate:.1f}, repeated 95% "
                         f"interval [{look.low:.1f}, {look.high:.1f}]).")
            continue
        corr = "" if c.correlation is None else f"{c.correlation:.2f}"
        name = f"{_label(a)} − {_label(b)}"
        role = ("primary" if first else
                f"Holm-adjusted over {n_rest}" if c.p_adjusted is not None else "single")
        adj = "" if c.p_adjusted is None else f"{c.p_adjusted:.3g}"
        cells.append((name, role, str(c.n), c.formatted(1), f"{c.coverage:.1%}",
                      f"{c.mean_difference:.1f}", f"{c.p_value:.3g}", adj,
                      _improvement(c, study.score), corr, c.verdict))
        what = f"paired {c.estimand} difference over {c.n} seeds: {c.formatted(1)}"
        if first:
            lines.append(f"**Primary comparison**, {name}: **{c.verdict}** ({what}, "
                         f"{c.coverage:.1%} interval; sign-test p = {c.p_value:.3g}).")
        else:
            lines.append(f"{name}: {c.verdict} ({what}; raw p = {c.p_value:.3g}"
                         + (f", Holm-adjusted p = {c.p_adjusted:.3g}" if adj else "") + ").")
    test = "sign test" if estimand == "median" else "t test"
    blocks: list[Block] = [tables.Table(
        ("Comparison", "Role", "Paired seeds", f"{estimand.capitalize()} difference [CI]",
         "Coverage", "Mean difference", f"p ({test})", "p (Holm)",
         "P(first beats second on a seed) [95% CI]", "Seed correlation", "Verdict"),
        tuple(cells),
        "Paired by training seed: every scheme trained with the same seeds and was tested on "
        f"{report_words('same_episodes')}, so each seed's difference removes the luck the two "
        "share. "
        + ("The estimand is the median per-seed difference, with the sign test's "
           "distribution-free interval (order statistics; its exact coverage is given: 5 "
           "seeds reach at most 93.8%), which keeps its coverage when a seed collapses; "
           if estimand == "median" else
           "The estimand is the mean per-seed difference, with Student's t interval (it "
           "under-covers for skewed differences); ")
        + "the mean difference is shown beside it. One comparison is primary (study.primary) "
        "and judged alone; every other is Holm-adjusted over the family of the others, and "
        "its verdict rests on the adjusted p. P(first beats second on a seed) is the share of "
        "shared seeds the first won (ties one half) with its exact Clopper-Pearson interval "
        "(bocurriculum.stats). These are the comparisons the verdicts rest on.",
    ), _List(tuple(lines))]
    if rounds:
        blocks += rounds[0]
    seeds = sorted(set().union(*(set(v) for v in scores.values())))
    rows = tuple((_label(sc), *(f"{by[s]:.1f}" if s in by else "–" for s in seeds))
                 for sc, by in scores.items())
    blocks.append(tables.Table(("Scheme", *(f"seed {s}" for s in seeds)), rows,
                               f"Run scores (mean {label} test {study.score_words}) per "
                               "training seed."))
    return blocks


def objective_words(study: StudyResults) -> str:
    """The search objective's axis label: the validation score, negated when minimised."""
    score = study.score
    sign = "" if score.sign > 0 else "− "
    return f"objective ({sign}validation {study.score_words})"


def _improvement(c, score) -> str:
    """P(first beats second on a seed) [95% CI] of a comparison: the chance of a higher
    score, or of a lower one where the score is minimised (ties count one half either way,
    so it is one minus the chance of a higher one)."""
    if score.sign > 0:
        return c.formatted_improvement(2)
    if c.p_improvement_low is None or c.p_improvement_high is None:
        return f"{1 - c.p_improvement:.2f}"
    return (f"{1 - c.p_improvement:.2f} [{1 - c.p_improvement_high:.2f}, "
            f"{1 - c.p_improvement_low:.2f}]")


SPENDING_NAMES = {"obrien-fleming": "O'Brien-Fleming", "pocock": "Pocock"}


def _rounds_blocks(study: StudyResults, scores: dict, primary: tuple[str, str] | None,
                   estimand: str) -> tuple[list[Block], Any] | None:
    """The primary comparison's rounds (``study.rounds``, more than one): each look's paired
    seeds, estimate, repeated confidence interval and decision, and why the rounds stopped;
    with the :class:`~bocurriculum.stats.SequentialResult`. None for one round."""
    from bocurriculum.stats import sequential_compare

    if len(study.rounds) < 2 or primary is None or not all(p in scores for p in primary):
        return None
    a, b = primary
    res = sequential_compare(scores[a], scores[b], study.rounds, estimand=estimand,
                             spending=study.spending)
    if not res.looks:
        return None
    why = {"resolved": "stopped: the primary comparison was resolved",
           "cap": f"stopped: the cap of {study.rounds[-1]} seeds was reached, not resolved",
           "waiting": f"in progress: the next round needs {res.next_round} seeds"}[res.stopped]
    rows = tuple((str(i + 1), str(look.n), f"{look.estimate:.1f}",
                  f"[{look.low:.1f}, {look.high:.1f}]", look.decision)
                 for i, look in enumerate(res.looks))
    table = tables.Table(
        ("Round", "Paired seeds", f"{estimand.capitalize()} difference",
         "Repeated 95% interval", "Decision"), rows,
        f"The primary comparison {_label(a)} − {_label(b)} over the rounds "
        f"{', '.join(map(str, study.rounds))} of paired seeds, {why}. Group-sequential rule "
        f"({SPENDING_NAMES.get(study.spending, study.spending)} alpha spending, "
        "bocurriculum.stats.sequential): "
        "the error over all rounds stays at 5%; each round's interval is a repeated "
        "confidence interval (simultaneous over the rounds).")
    return [table], res


def _run_level_blocks(study: StudyResults, n_boot: int, seed: int,
                      add: Callable[[str, str, str, Callable[[Path], Path]], None],
                      reference: str | None = None, primary: Sequence[str] | None = None,
                      estimand: str | None = None) -> list[Block]:
    """The comparison of curricula over training seeds."""
    hard = next((n for n, r in set_roles(study.setting).items() if r == "hard"
                 and any((sc, "hard") in study.eval_runs for sc in SCHEME_ORDER)), "hard")
    data = run_matrices(study, "hard")
    blocks: list[Block] = [_Heading(2, "Schemes compared over training seeds")]
    # study.json's reference (BO in studies from before study.reference: its migration);
    # without a study.json, BO
    ref = reference or study.reference or "bo"
    name = _label(ref)
    if len(data) < 2 or ref not in data:
        blocks.append(_Para(f"Not enough per-seed test results yet (eval/{{scheme}}/seed_*/"
                            f"hard.csv for the {name} and at least one other scheme)."))
        return blocks
    boot = min(n_boot, RUN_BOOT_MAX)
    aggregates = stats.aggregate(data, n_boot=boot, seed=seed)
    n_eps = next(iter(data.values())).shape[1]
    cells = [(_label(sc), str(data[sc].shape[0]), str(agg["mean"]), str(agg["iqm"]))
             for sc, agg in aggregates.items()]
    words, score = study.score_words, study.score
    scored = "" if score.is_return else (
        f" The study's score is `{score.name}` (study.score), {score.better} is better: a "
        f"paired difference {'above' if score.sign > 0 else 'below'} 0 favours the first "
        "scheme.")
    blocks.append(tables.Table(
        ("Scheme", "Seeds", f"Mean {words} [95% CI]", "IQM [95% CI]"), tuple(cells),
        f"Run score = mean test {words} of one training seed's agent over the same {n_eps} "
        f"{hard} test episodes.{scored} Mean and IQM over seeds with stratified-bootstrap "
        "95% CIs "
        f"({boot} resamples; bocurriculum.stats). Each scheme on its own: the "
        "comparisons between schemes are the paired ones below.",
    ))
    blocks += _paired_blocks(study, hard, ref, primary_of(study, ref, primary),
                             estimand or study.estimand or "median")
    labels = {k: _label(k) for k in data}
    add("profile", "Performance profile",
        "Performance profile: fraction of training seeds whose run score exceeds τ, with "
        "95% bootstrap bands.",
        lambda p: figures.plot_performance_profile(data, p, n_boot=boot, seed=seed,
                                                   labels=labels))
    curves = validation_curves(study)
    if curves:
        add("sample_efficiency", "Sample efficiency",
            f"Sample efficiency: validation {words} against training episode, IQM over "
            "training seeds with 95% stratified-bootstrap bands.",
            lambda p: figures.plot_sample_efficiency(curves, p, n_boot=boot, seed=seed,
                                                     labels=labels,
                                                     xlabel="training episode",
                                                     ylabel=f"validation {words}"))
    return blocks


def build_run_figures(run_dir: str | Path) -> dict[str, Path]:
    """The training curves of one training run (``bocurriculum train --out DIR``): its
    return per episode and its validations, as ``DIR/figures/training.png`` and
    ``validation.png`` (each written when the run has the data).

    Raises:
        FileNotFoundError: if ``run_dir`` does not exist.
        BocurriculumError: if it holds neither training episodes nor validations.
    """
    notes: list[str] = []
    run = load_run(run_dir, notes)
    for note in notes:  # damaged or cut-off files: said, and plotted as far as they go
        print(f"note: {note}", file=sys.stderr)
    config = {}
    try:
        config = json.loads((run.path / "config.json").read_text())
    except (OSError, ValueError):
        pass
    scheme = str(config.get("scheme") or "default") if isinstance(config, dict) else "default"
    fig_dir = run.path / "figures"
    written: dict[str, Path] = {}
    for name, column, data, plot in (
        ("training", "return", run.episodes, figures.plot_training_rewards),
        ("validation", "return_mean", run.evaluations, figures.plot_validation),
    ):
        if len(data.get(column, ())) > 0:  # no episodes (or no validations) yet: no figure
            written[f"figures/{name}.png"] = plot({scheme: run}, fig_dir / f"{name}.png")
    if not written:
        raise BocurriculumError(f"{run.path} holds no training episodes and no validations "
                                "(episodes.csv, evaluations.csv); pass a run directory "
                                "written by `bocurriculum train --out DIR`")
    return written


def build_report(study_dir: str | Path, *, n_boot: int = 10_000, seed: int = 0,
                 track_seeds: Sequence[int] = TRACK_SEEDS, reference: str | None = None,
                 primary: Sequence[str] | None = None, estimand: str | None = None
                 ) -> dict[str, Path]:
    """Writes ``report.md``, ``report.html`` and the figures of a study.

    Missing pieces (no BO search yet, no evaluation, ...) are skipped with a note in the
    report; whatever exists is reported.

    Args:
        study_dir: the study directory (``bocurriculum run --out DIR``).
        n_boot: bootstrap resamples of every confidence interval.
        seed: base seed of the bootstrap (the same seed gives the same report).
        track_seeds: seeds of the sample tracks of Figure 1 (empty: no Figure 1).
        reference: the scheme the run-level comparison is against (default: the study's
            ``study.reference``, else ``bo``, else the first scheme).
        primary: the primary comparison ``(a, b)`` (default: the study's ``study.primary``,
            else ``bo`` - ``manual``, else the reference against the first other scheme).
        estimand: ``"median"`` or ``"mean"`` of the paired verdicts (default: the study's
            ``study.estimand``, else the median).

    Returns:
        The files of the report, keyed by their path relative to ``study_dir``:
        ``"report.md"``, ``"report.html"``, one ``"figures/NAME.png"`` per figure written
        (``tracks``, ``training``, ``validation``, ``buckets``, ``bo_progress``,
        ``posterior``) and ``"eval/bo_hard.gif"`` when the study has the video.

    Raises:
        FileNotFoundError: if ``study_dir`` does not exist.
        BocurriculumError: if it holds no study.
    """
    study = load_study(study_dir)
    with family_of_report(study.family):
        return _build(study, n_boot, seed, track_seeds, reference, primary, estimand)


def _results_table(eval_summary, setting: str, family) -> tables.Table:
    """Test results per scheme and set: the return and the family's metric summaries (for a
    family without the paper's Table I)."""
    from bocurriculum.report.labels import set_label, set_rank

    names = [m.summary_name for m in family.metrics if m.summary_name]
    rows = []
    for scheme in sorted(eval_summary, key=tables.scheme_rank):
        for name in sorted(eval_summary[scheme], key=lambda n: set_rank(n, setting)):
            s = eval_summary[scheme][name]
            rows.append((SCHEME_LABELS.get(scheme, scheme), set_label(name, setting),
                         f"{s.get('episodes', 0):.0f}",
                         f"{s['return_mean']:.1f} ± {s['return_std']:.1f}",
                         *(f"{s[n]:.3g}" if isinstance(s.get(n), (int, float)) else "–"
                           for n in names)))
    return tables.Table(("Training scheme", "Test set", "Episodes", "Return", *names),
                        tuple(rows), f"Test results of family {family.name!r}: mean ± std "
                        "of the return over the test episodes of every seed's agent, pooled; "
                        "the family's metrics as means over the same episodes.")


@dataclass
class _Report:
    """What the report's sections share while one report is built: the study, the
    caller's choices, the family's report hook, and the figures written and skipped."""

    study: StudyResults
    n_boot: int
    seed: int
    track_seeds: Sequence[int]
    reference: str | None
    primary: Sequence[str] | None
    estimand: str | None
    hook: Any
    fig_dir: Path
    written: dict[str, Path] = field(default_factory=dict)
    skipped: list[str] = field(default_factory=list)

    def figure(self, name: str, what: str, caption: str, draw: Callable[[Path], Path]
               ) -> _Image | None:
        """Draws ``figures/NAME.png``; None (and a note) where it cannot be drawn."""
        try:
            path = draw(self.fig_dir / f"{name}.png")
        except (ValueError, ImportError, BocurriculumError) as err:
            self.skipped.append(f"{what} skipped: {err}")
            return None
        self.written[f"figures/{path.name}"] = path
        return _Image(path, f"figures/{path.name}", caption, what)

    def adder(self, into: list[Block]) -> Callable[[str, str, str, Callable[[Path], Path]], None]:
        """``add(name, what, caption, draw)``: a figure drawn into ``into``."""
        def add(name: str, what: str, caption: str, draw: Callable[[Path], Path]) -> None:
            image = self.figure(name, what, caption, draw)
            if image is not None:
                into.append(image)
        return add


def _opening(r: _Report) -> list[Block]:
    cited = report_words("reference")  # the work the family's report follows, if any
    return [_Heading(1, f"Study report: {r.study.root.resolve().name}"), _Para(
        "Generated by `bocurriculum report` from the files of this study directory; every "
        "number and statement below is computed from them."
        + (f" Reference: {cited}." if cited else ""))]


def _what_ran(r: _Report) -> list[Block]:
    return _summary_blocks(r.study)


def _over_seeds(r: _Report) -> list[Block]:
    """The comparison of curricula over training seeds, then its figures."""
    run_figs: list[Block] = []
    return [*_run_level_blocks(r.study, r.n_boot, r.seed, r.adder(run_figs), r.reference,
                               r.primary, r.estimand), *run_figs]


def _test_results(r: _Report) -> list[Block]:
    """Table I: the family's (the hook's), or the return and metrics per scheme and set."""
    study = r.study
    blocks: list[Block] = [_Heading(2, getattr(r.hook, "title", "Test results")),
                           _Para("Over the test episodes of every training seed's agent, "
                                 "pooled.")]
    if study.eval_summary:
        blocks += (r.hook.tables(study.eval_summary, study.setting) if hasattr(r.hook, "tables")
                   else [_results_table(study.eval_summary, study.setting, study.family)])
    else:
        blocks.append(_Para("No evaluation results yet (eval/summary.json missing)."))
    return blocks


def _curricula(r: _Report) -> list[Block]:
    """Table II: the manual and BO curricula."""
    study = r.study
    curricula = {k: study.runs[k].curriculum for k in ("manual", "bo") if k in study.runs}
    return [_Heading(2, report_words("curricula_title")),
            tables.table2(curricula, study.setting, paper=bool(report_words("paper_curricula")))]


def _one_network_each(r: _Report) -> list[Block]:
    """Paired differences between one network per scheme (and the family's ordering)."""
    study, setting = r.study, r.study.setting
    blocks: list[Block] = [_Heading(2, "Paired differences between one network per scheme"),
                           _Para(
        "The first final seed's agent of each scheme on the same test episodes. Intervals "
        "over episodes describe these three networks, not the curricula; the comparison over "
        "training seeds above is the one about curricula.")]
    diffs = tables.paired_differences(study.eval_episodes, setting, n_boot=r.n_boot,
                                      seed=r.seed)
    hard = set_roles(setting)
    hard_name = next((n for n, role in hard.items() if role == "hard"
                      and any(d.set_name == n for d in diffs)), "hard")
    if diffs:
        blocks.append(tables.paired_table(diffs, setting, r.n_boot))
    else:
        blocks.append(_Para("No paired per-episode results yet (eval/{scheme}_{set}.csv)."))
    if r.hook is not None and hasattr(r.hook, "ordering"):  # CarRacing: the paper's ordering
        heading, text = r.hook.ordering(diffs, hard_name)
        blocks += [_Heading(3, heading), _Para(text)]
    return blocks


def _signal(r: _Report) -> list[Block]:
    """Did the search find a signal? (with the GP's diagnostics)"""
    study = r.study
    if study.best is None:
        return []
    baselines = {k: run.curriculum.changepoints for k, run in study.runs.items()
                 if k != "bo" and run.curriculum is not None
                 and run.curriculum.is_sequence}
    blocks: list[Block] = [_Heading(2, "Did the search find a signal?"),
                           *(_Para(s) for s in signal.signal_sentences(study.best, baselines))]
    if study.best.diagnostics:
        blocks.append(signal.diagnostics_table(study.best.diagnostics))
    return blocks


def _trials(r: _Report) -> list[Block]:
    """The search's and the confirmation's trials, and the selection."""
    study = r.study
    blocks: list[Block] = [_Heading(2, "Search and confirmation trials")]
    if study.best is not None and study.best.confirmed:
        conf = "; ".join(
            f"trial {c['trial']} {list(c['point'])}: "
            + ("failed" if c.get("mean") is None else f"{c['mean']:.1f} ± {c['stderr']:.1f}")
            for c in study.best.confirmed)
        blocks.append(_Para(
            f"Selection: {study.best.rule}. Confirmed (mean ± s.e. over fresh "
            f"seeds, validation episodes): {conf}. Chosen: {list(study.best.point)}"
            + (f" in the {study.best.space} space" if study.best.space else "")
            + (", schedule " + ", ".join(f"{r_} {p}" for r_, p in study.best.schedule)
               if study.best.schedule else "") + "."))
    best_id = study.best.trial if study.best is not None else None
    if study.trials:
        blocks.append(tables.trials_table(study.trials, best_id,
                                          study.section("search").get("space", "changepoints")))
    else:
        blocks.append(_Para("No BO trials yet."))
    return blocks


def _figures(r: _Report) -> list[Block]:
    """The family's figures, the training curves, the difficulty levels, the search's
    figures and the video."""
    study, setting = r.study, r.study.setting
    fig_blocks: list[Block] = []
    add = r.adder(fig_blocks)
    numbers = report_words("figure_numbers")

    def add_numbered(name: str, what: str, caption: str, draw: Callable[[Path], Path]) -> None:
        """A figure that a paper may number (the family's ``figure_numbers``)."""
        if name in numbers:
            what, prefix = numbers[name]
            caption = f"{prefix}: {caption}"
        else:
            caption = caption[0].upper() + caption[1:]
        add(name, what, caption, draw)

    if r.hook is not None and hasattr(r.hook, "figures"):
        r.hook.figures(add, setting, r.track_seeds)  # the family's own (CarRacing: Figure 1)
    # the paper shows the manual and BO curricula; PPO-Default beside them shows whether
    # training learns at all at this budget
    curve_runs = {k: v for k, v in study.runs.items() if k in ("default", "manual", "bo")}
    add_numbered("training", "Training return",
                 "training return per episode of the first final seed's run, raw (faint) and "
                 "smoothed; dashed lines are the curriculum changepoints.",
                 lambda p: figures.plot_training_rewards(curve_runs, p))
    add_numbered("validation", "Validation return",
                 "validation return during training, mean ± std over the validation "
                 "episodes of each evaluation.",
                 lambda p: figures.plot_validation(study.runs, p))
    buckets = tables.bucket_rows(study.eval_episodes, setting, n_boot=r.n_boot, seed=r.seed)
    add_numbered("buckets", "Difficulty levels",
                 "mean test return per difficulty level of one network per scheme (the first "
                 "final seed), 95% bootstrap CI error bars over its episodes.",
                 lambda p: figures.plot_buckets(buckets, p, setting))
    if buckets:
        fig_blocks.append(tables.bucket_table(buckets, setting))
    objective_label = objective_words(study)
    best_id = study.best.trial if study.best is not None else None
    if study.searched or study.trials:
        add("bo_progress", "BO progress",
            "Search progress: objective (mean ± s.e. over its seeds) of every finished trial, "
            "warm-up, BO and confirmation trials marked apart, with the search's best mean so far.",
            lambda p: figures.plot_bo_progress(study.trials, p, best_id, objective_label))
    if any(t.phase == "random" for t in study.trials):
        picks = {name: float(b.objective) for name, b in (("bo", study.best),
                                                         ("random", study.random_best))
                 if b is not None and b.objective is not None}
        n_warm = sum(t.phase == "warmup" for t in study.trials)
        add("search_comparison", "BO against random search",
            "BO against random search with the same trials and seeds per trial: each search's "
            "best observed mean so far against its trial number (the warm-up is shared), and "
            "the confirmed mean of each search's pick on fresh seeds as a diamond.",
            lambda p: figures.plot_search_comparison(study.trials, p, picks, n_warm,
                                                     objective_label))
    if study.posterior is not None:
        pairs = list(study.posterior.pairs)
        add("posterior", "GP posterior",
            "GP posterior mean (left) and std (right) of the objective over each pair of "
            "changepoints (the other changepoint held at the best point), evaluated points "
            "in white, the best as a star.",
            lambda p: figures.plot_posterior(pairs, p, study.posterior.X, study.posterior.y))
    elif study.searched:
        r.skipped.append("GP posterior figure skipped: no search/posterior.npz")
    if study.video is not None:
        r.written[study.video.relative_to(study.root).as_posix()] = study.video
        fig_blocks.append(_Image(study.video, study.video.relative_to(study.root).as_posix(),
                                 report_words("video_caption"), "video"))
    elif study.searched:
        r.skipped.append("video skipped: no eval/bo_hard.gif")
    return [_Heading(2, "Figures"), *fig_blocks]


def _missing(r: _Report) -> list[Block]:
    """What could not be read or drawn (last: the sections before it add to it)."""
    notes = list(r.study.notes) + r.skipped
    return [_Heading(2, "Missing pieces"), _List(tuple(notes))] if notes else []


#: The report's sections in order: each ``section(report) -> blocks``.
SECTIONS: tuple[Callable[[_Report], list[Block]], ...] = (
    _opening, _what_ran, _over_seeds, _test_results, _curricula, _one_network_each, _signal,
    _trials, _figures, _missing)


def _build(study, n_boot, seed, track_seeds, reference, primary, estimand) -> dict[str, Path]:
    fig_dir = study.root / "figures"
    fig_dir.mkdir(exist_ok=True)
    report = _Report(study, n_boot, seed, track_seeds, reference, primary, estimand,
                     study.family.report_hook(), fig_dir)
    blocks = [block for section in SECTIONS for block in section(report)]
    title = f"Study report: {study.root.resolve().name}"
    written = report.written
    written["report.md"] = _write_text(study.root / "report.md", render_markdown(blocks))
    written["report.html"] = _write_text(study.root / "report.html", render_html(blocks, title))
    return written
