"""The report's tables, as pure functions of loaded data.

Every table is a :class:`Table` (headers, rows of strings, a caption) that renders itself as
Markdown or HTML; the numbers behind it come from ``*_rows`` functions, from the paired
differences of one network per scheme on the same test episodes (:func:`paired_differences`,
:func:`bucket_rows`) and from the statistics of :mod:`bocurriculum.stats` (the bootstraps
:func:`paired_bootstrap` and :func:`bootstrap_mean` are re-exported here), so tests and other
tools can use them directly.
"""

from __future__ import annotations

import math
import re
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import markdown
import numpy as np

from bocurriculum.curriculum import PAPER_EPISODES, SPACES, Curriculum
from bocurriculum.evaluation.metrics import EpisodeResult
from bocurriculum.report.labels import (
    SCHEME_LABELS,
    SCHEME_ORDER,
    bucket_names,
    fmt_signed,
    report_words,
    scheme_rank,
    set_label,
    set_role,
    set_roles,
)
from bocurriculum.stats import MIN_PAIRS, bootstrap_mean, paired_bootstrap

__all__ = [
    "COMPARISONS", "SCHEME_LABELS", "SCHEME_ORDER",
    "PairedDifference", "Table", "bootstrap_mean", "bucket_names", "bucket_rows",
    "bucket_table", "ordering_statement", "pair_episodes", "paired_bootstrap",
    "paired_differences", "paired_table", "runs_table", "set_label", "set_roles", "table2",
    "timings_table", "trial_rows", "trials_table",
]


# ------------------------------------------------------------------------------- Table
@dataclass(frozen=True)
class Table:
    """A rendered table: header cells, rows of cells (strings), a caption.

    Attributes:
        headers: column titles.
        rows: the cells, one tuple per row, as long as ``headers``.
        caption: a sentence shown under the table (may be empty).
    """

    headers: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    caption: str = ""

    def __post_init__(self):
        for i, row in enumerate(self.rows):
            if len(row) != len(self.headers):
                raise ValueError(
                    f"table row {i} has {len(row)} cells but there are {len(self.headers)} "
                    f"columns ({list(self.headers)}); got {list(row)}"
                )

    def to_markdown(self) -> str:
        """GitHub-flavoured Markdown, caption in italics below."""

        def cell(v: str) -> str:
            return str(v).replace("|", "\\|").replace("\n", " ")

        lines = ["| " + " | ".join(cell(h) for h in self.headers) + " |",
                 "|" + "|".join("---" for _ in self.headers) + "|"]
        lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in self.rows]
        if self.caption:
            lines += ["", f"*{self.caption}*"]
        return "\n".join(lines)

    def to_html(self) -> str:
        """An HTML ``<table>`` with the caption as ``<caption>``; the Markdown in its cells
        (bold, italics, links, code) rendered as :func:`inline_html` renders it."""
        esc = inline_html
        out = ["<table>"]
        if self.caption:
            out.append(f"<caption>{esc(self.caption)}</caption>")
        out.append("<thead><tr>" + "".join(f"<th>{esc(h)}</th>" for h in self.headers)
                   + "</tr></thead><tbody>")
        for row in self.rows:
            out.append("<tr>" + "".join(f"<td>{esc(str(v))}</td>" for v in row) + "</tr>")
        out.append("</tbody></table>")
        return "\n".join(out)


_MARKDOWN = markdown.Markdown(output_format="html")
# Text, never markup: raw HTML in a cell or a caption (a user's parameter name, an error
# message) is escaped, not passed through as Python-Markdown does by default.
_MARKDOWN.preprocessors.deregister("html_block")
_MARKDOWN.inlinePatterns.deregister("html")


def inline_html(text: str) -> str:
    """One line of the report's Markdown (bold, italics, links, code spans; raw HTML, ``<``
    and ``&`` escaped) as HTML, by Python-Markdown, the library the Markdown files are
    written for."""
    _MARKDOWN.reset()
    out = _MARKDOWN.convert(text)
    return out[3:-4] if out.startswith("<p>") and out.endswith("</p>") else out


def _fmt(value: Any, digits: int) -> str:
    if value is None:
        return "–"
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value)
    return "–" if math.isnan(v) else f"{v:.{digits}f}"


# ----------------------------------------------------------------------------- Table II
def table2(curricula: Mapping[str, Curriculum | None], setting: str = "both",
           paper: bool = True) -> Table:
    """Table II: the manual and BO curricula as episode ranges per psi, with the paper's
    (``paper``).

    Args:
        curricula: ``{"manual": ..., "bo": ...}``; missing or None entries give ``–`` cells.
        setting: the curriculum setting (gives the paper's ranges, for 1000 episodes).
        paper: show the paper's ranges beside this run's (CarRacing's report); False: this
            run's curricula alone (a family no paper reports).
    """
    from bocurriculum.report.labels import report_family

    setting_obj = report_family().setting(setting)
    published = {
        "manual": setting_obj.curriculum(setting_obj.manual, PAPER_EPISODES),
        "bo": (None if setting_obj.paper_bo is None
               else setting_obj.curriculum(setting_obj.paper_bo, PAPER_EPISODES)),
    }
    ours = {k: curricula.get(k) for k in ("manual", "bo")}
    reference = ours["manual"] or ours["bo"] or published["manual"]
    columns = [ours["manual"], ours["bo"], *((published["manual"], published["bo"])
                                               if paper else ())]
    n = max((len(c.stages) for c in columns if c is not None), default=len(reference.stages))
    ref_rows = reference.table()
    rows = []
    for i in range(n):
        psi = ref_rows[i][1] if i < len(ref_rows) else "–"
        cells = []
        for c in columns:
            if c is None or i >= len(c.stages):
                cells.append("–")
                continue
            rng, stage_psi = c.table()[i]
            cells.append(rng if stage_psi == psi else f"{rng} {stage_psi}")
        rows.append((psi, *cells))
    unit = reference.unit
    budget = (ours["manual"] or ours["bo"]).budget if (ours["manual"] or ours["bo"]) else None
    caption = f"Ranges in training {unit}, inclusive."
    if not paper:
        if budget is not None:
            caption += f" This run trains for {budget} {unit}."
        return Table(("ψ", "Manual range", "BO range"), tuple(rows), caption)
    if budget is not None:
        caption += f" This run trains for {budget} {unit}; the paper for {PAPER_EPISODES}."
    if ours["bo"] is not None and budget is not None and budget != PAPER_EPISODES:
        scaled = [round(c * PAPER_EPISODES / budget) for c in ours["bo"].changepoints]
        caption += f" This run's BO changepoints scaled to {PAPER_EPISODES}: {scaled}."
    return Table(
        ("ψ", "Manual range (this run)", "BO range (this run)", "Manual range (paper)",
         "BO range (paper)"),
        tuple(rows), caption,
    )


# ------------------------------------------------- paired differences (one network)
COMPARISONS = (("bo", "manual"), ("bo", "default"), ("manual", "default"))
"""Paired comparisons ``(first, second)``: differences are ``first - second``."""
@dataclass(frozen=True)
class PairedDifference:
    """``first - second`` on the same test episodes of one set.

    Attributes:
        set_name: the evaluation set.
        first, second: the schemes compared.
        metric: the per-episode field compared (``episode_return``, ...).
        n: number of paired episodes.
        mean_diff, lo, hi: mean difference and its bootstrap 95% CI.
    """

    set_name: str
    first: str
    second: str
    metric: str
    n: int
    mean_diff: float
    lo: float
    hi: float

    @property
    def resolved(self) -> bool:
        """The CI excludes 0 and rests on at least :data:`MIN_PAIRS` paired episodes."""
        return self.n >= MIN_PAIRS and (self.lo > 0 or self.hi < 0)

    @property
    def why_not(self) -> str:
        """Why an unresolved difference is not resolved (empty where it is resolved)."""
        if self.resolved:
            return ""
        if self.lo <= 0 <= self.hi:
            return "CI contains 0"
        return f"too few episodes: {self.n} paired, a verdict needs {MIN_PAIRS}"

    @property
    def verdict(self) -> str:
        """``first higher``, ``second higher`` (:attr:`resolved`) or ``not resolved`` and
        why."""
        if not self.resolved:
            return f"not resolved ({self.why_not})"
        if self.lo > 0:
            return f"{SCHEME_LABELS.get(self.first, self.first)} higher"
        return f"{SCHEME_LABELS.get(self.second, self.second)} higher"


def pair_episodes(a: Sequence[EpisodeResult], b: Sequence[EpisodeResult]
                  ) -> tuple[list[EpisodeResult], list[EpisodeResult]]:
    """The episodes of ``a`` and ``b`` that are the same test episode, in ``a``'s order.

    Episodes match on their seed and parameters (each rounded to 6 decimals).
    """
    def key(r: EpisodeResult) -> tuple:
        return (r.seed, *((k, round(v, 6)) for k, v in r.psi))

    by_key = {key(r): r for r in b}
    pairs = [(r, by_key[key(r)]) for r in a if key(r) in by_key]
    return [p[0] for p in pairs], [p[1] for p in pairs]


def paired_differences(
    eval_episodes: Mapping[tuple[str, str], Sequence[EpisodeResult]],
    setting: str = "both",
    comparisons: Sequence[tuple[str, str]] = COMPARISONS,
    metric: str = "episode_return",
    n_boot: int = 10_000,
    seed: int = 0,
) -> list[PairedDifference]:
    """Paired differences of every comparison on every set both schemes were evaluated on.

    Each (set, comparison) draws from its own generator, seeded by ``seed`` and the names, so
    a result does not depend on which other comparisons are computed.

    Args:
        eval_episodes: per-episode results by ``(scheme, set_name)``.
        setting: the curriculum setting (orders the sets: hard, its stochastic variant, the
            buckets, easy, others).
        comparisons: ``(first, second)`` pairs.
        metric: an :class:`EpisodeResult` field or property.
        n_boot: bootstrap resamples.
        seed: base seed.

    Returns:
        One :class:`PairedDifference` per (set, comparison) with at least one shared episode.
    """
    sets = {name for _, name in eval_episodes}

    def order(name: str) -> tuple[int, str]:
        base = name.removesuffix("_stochastic")
        role = set_role(base, setting) or ""
        if role == "hard":
            return (0 if base == name else 1, name)
        if role.startswith("bucket"):
            return (2, role)
        return (3 if role == "easy" else 4, name)

    out = []
    for name in sorted(sets, key=order):
        for first, second in comparisons:
            if (first, name) not in eval_episodes or (second, name) not in eval_episodes:
                continue
            a, b = pair_episodes(eval_episodes[(first, name)], eval_episodes[(second, name)])
            if not a:
                continue
            va = np.array([float(getattr(r, metric)) for r in a])
            vb = np.array([float(getattr(r, metric)) for r in b])
            keep = np.isfinite(va) & np.isfinite(vb)
            if not keep.any():
                continue
            rng = np.random.default_rng([seed, zlib.crc32(f"{name}/{first}-{second}/{metric}"
                                                          .encode())])
            mean, lo, hi = paired_bootstrap(va[keep], vb[keep], n_boot, rng)
            out.append(PairedDifference(name, first, second, metric, int(keep.sum()),
                                        mean, lo, hi))
    return out


def ordering_statement(diffs: Sequence[PairedDifference], set_name: str = "hard") -> str:
    """Whether the paper's ordering BO ≥ manual > default holds on ``set_name``, from the CIs.

    The ordering "holds" only when both the BO − manual and the manual − default intervals
    lie above 0, "does not hold" when either lies below 0 (each on at least :data:`MIN_PAIRS`
    paired episodes, :attr:`PairedDifference.resolved`), and is "not resolved" otherwise.
    The intervals are over test episodes of one network per scheme, so this is a claim about
    those networks; the run-level comparison (:mod:`bocurriculum.stats.runs`) is the one about
    curricula.
    """
    by = {(d.first, d.second): d for d in diffs if d.set_name == set_name}
    bm, md, bd = by.get(("bo", "manual")), by.get(("manual", "default")), by.get(("bo", "default"))
    if bm is None or md is None:
        missing = [n for n, d in (("BO − manual", bm), ("manual − default", md)) if d is None]
        return (f"The paper's ordering BO ≥ manual > default on the {set_name} set cannot be "
                f"checked: no paired results for {' and '.join(missing)}.")

    def ci(d: PairedDifference) -> str:
        return f"{fmt_signed(d.mean_diff)} [{fmt_signed(d.lo)}, {fmt_signed(d.hi)}] over {d.n} episodes"

    def why(d: PairedDifference) -> str:  # why an unresolved interval gives no verdict
        return ("the interval contains 0" if d.lo <= 0 <= d.hi else
                f"{d.n} paired episodes are too few for a verdict (it needs {MIN_PAIRS})")

    def above(d: PairedDifference) -> bool:
        return d.resolved and d.lo > 0

    def below(d: PairedDifference) -> bool:
        return d.resolved and d.hi < 0

    if above(bm):
        first = f"BO ≥ manual holds, and BO is higher beyond the interval (BO − manual {ci(bm)})"
    elif below(bm):
        first = f"BO ≥ manual does not hold: manual is higher (BO − manual {ci(bm)})"
    else:
        lead = ("the point estimates are equal" if bm.mean_diff == 0 else
                f"the point estimate favours {'BO' if bm.mean_diff > 0 else 'manual'}")
        first = (f"BO ≥ manual is not contradicted, but {why(bm)}, so the data "
                 f"do not resolve the order (BO − manual {ci(bm)}; {lead})")
    if above(md):
        second = f"manual > default holds (manual − default {ci(md)})"
    elif below(md):
        second = f"manual > default does not hold: default is higher (manual − default {ci(md)})"
    else:
        second = (f"manual > default is not established: {why(md)} "
                  f"(manual − default {ci(md)})")
    if above(bm) and above(md):
        verdict = "holds"
    elif below(bm) or below(md):
        verdict = "does not hold"
    elif any(d.lo <= 0 <= d.hi for d in (bm, md) if not d.resolved):
        verdict = "is not resolved (an interval contains 0)"
    else:
        verdict = "is not resolved (too few paired episodes)"
    text = (f"On the {set_name} set the paper's ordering BO ≥ manual > default {verdict} for "
            f"these networks (one trained network per scheme, intervals over test episodes: a "
            f"claim about these networks, not about curricula): {first}; {second}.")
    if bd is not None:
        text += f" For reference, BO − default is {ci(bd)}."
    return text


def paired_table(diffs: Sequence[PairedDifference], setting: str = "both",
                 n_boot: int | None = None) -> Table:
    """The paired differences as a table (one row per set and comparison)."""
    rows = tuple(
        (set_label(d.set_name, setting),
         f"{SCHEME_LABELS.get(d.first, d.first)} − {SCHEME_LABELS.get(d.second, d.second)}",
         str(d.n), fmt_signed(d.mean_diff), f"[{fmt_signed(d.lo)}, {fmt_signed(d.hi)}]", d.verdict)
        for d in diffs
    )
    metric = diffs[0].metric if diffs else "episode_return"
    boot = f"{n_boot} " if n_boot else ""
    return Table(
        ("Test setting", "Difference", "Paired episodes", "Mean difference", "95% CI", "Verdict"),
        rows,
        f"Differences of {metric} on the very same test episodes "
        f"({report_words('episode_key')}); 95% "
        f"percentile-bootstrap intervals over {boot}resamples of the episodes.",
    )


# ----------------------------------------------------------------- buckets (Fig. 3)
def bucket_rows(
    eval_episodes: Mapping[tuple[str, str], Sequence[EpisodeResult]],
    setting: str = "both",
    n_boot: int = 10_000,
    seed: int = 0,
) -> dict[str, list[tuple[str, float, float, float, int]]]:
    """Mean return per difficulty bucket for each scheme, with bootstrap 95% CIs.

    Returns:
        ``{scheme: [(set_name, mean, lo, hi, n), ...]}`` from easiest to hardest bucket,
        schemes in the paper's order; schemes without bucket results are left out.
    """
    names = bucket_names(sorted({name for _, name in eval_episodes}), setting)
    out: dict[str, list[tuple[str, float, float, float, int]]] = {}
    for scheme in sorted({s for s, _ in eval_episodes}, key=scheme_rank):
        rows = []
        for name in names:
            results = eval_episodes.get((scheme, name))
            if not results:
                continue
            rng = np.random.default_rng([seed, zlib.crc32(f"{name}/{scheme}".encode())])
            mean, lo, hi = bootstrap_mean([r.episode_return for r in results], n_boot, rng)
            rows.append((name, mean, lo, hi, len(results)))
        if rows:
            out[scheme] = rows
    return out


def bucket_table(rows: Mapping[str, Sequence[tuple[str, float, float, float, int]]],
                 setting: str = "both") -> Table:
    """Mean return per bucket (rows) and scheme (columns), ``mean [lo, hi]``."""
    schemes = list(rows)
    names = bucket_names(sorted({r[0] for v in rows.values() for r in v}), setting)
    cells = {(s, r[0]): f"{r[1]:.0f} [{r[2]:.0f}, {r[3]:.0f}]" for s in schemes for r in rows[s]}
    counts = {r[0]: r[4] for v in rows.values() for r in v}
    return Table(
        ("Difficulty level", "Episodes", *(SCHEME_LABELS.get(s, s) for s in schemes)),
        tuple((set_label(n, setting), str(counts[n]), *(cells.get((s, n), "–") for s in schemes))
              for n in names),
        f"Mean test return per difficulty level (ψ = {report_words('symbols')}), bootstrap "
        "95% CI in brackets.",
    )


# ------------------------------------------------------------------------------ trials
def _point(point: Sequence[int]) -> str:
    return "[" + ", ".join(str(int(v)) for v in point) + "]"


def trial_rows(trials: Sequence[Any]) -> list[dict[str, Any]]:
    """Trials as dicts: ``id, phase, point, objective, status, duration, attempts, error``."""
    return [
        {"id": t.id, "phase": t.phase, "point": list(t.point), "objective": t.objective,
         "stderr": getattr(t, "stderr", None), "seeds": list(getattr(t, "seeds", ()) or ()),
         "status": t.status, "duration": t.duration, "attempts": t.attempts, "error": t.error}
        for t in trials
    ]


def trials_table(trials: Sequence[Any], best_id: int | None = None,
                 space: str = "changepoints") -> Table:
    """All trials (warm-up, BO and confirmation) with the mean and standard error of their
    seeds' objectives. ``space``: the name of the search space their points are in (its
    ``point_label`` heads their column).

    Args:
        trials: ``TrialRecord``-like objects (``id, phase, point, objective, status,
            duration, attempts, metrics, error``).
        best_id: id of the chosen trial, marked in the last column.
    """
    rows = []
    for r in trial_rows(trials):
        note = []
        if best_id is not None and r["id"] == best_id:
            note.append("chosen")
        if r["status"] != "done" and r["error"]:
            note.append(re.sub(r"\s+", " ", str(r["error"]))[:80])
        se = "" if r["stderr"] is None else f" ± {r['stderr']:.1f}"
        rows.append((str(r["id"]), r["phase"], _point(r["point"]),
                     ",".join(str(v) for v in r["seeds"]),
                     _fmt(r["objective"], 1) + (se if r["objective"] is not None else ""),
                     r["status"], _fmt(r["duration"], 0), str(r["attempts"]), "; ".join(note)))
    point = SPACES[space].point_label
    return Table(
        ("Trial", "Phase", point, "Seeds", "Objective (mean ± s.e.)", "Status",
         "Run time (s)", "Attempts", "Note"),
        tuple(rows),
        "Objective: the mean over the trial's training seeds of each run's score on "
        "validation episodes (never test episodes), ± its standard error; higher is better. "
        "Confirmation trials retrain the GP's top candidates with fresh seeds.",
    )


# ------------------------------------------------------------------------ what ran
def _hms(seconds: float) -> str:
    s = round(float(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def timings_table(timings: Mapping[str, float],
                  busy: Mapping[str, tuple[float, float]] | None = None,
                  beside: Mapping[str, str] | None = None) -> Table:
    """Wall-clock time per pipeline step, plus the total; with ``busy`` (``{step: (seconds
    its training runs were in flight, the slot-seconds it had)}``), how full its training
    slots were (not clipped: above 100% would show an overcount). ``beside`` (``{step: the
    step it ran beside}``): steps that ran at the same time as another, on slots that one
    could not use; their time is not added to the total (their runs and slots are)."""
    busy = dict(busy or {})
    beside = dict(beside or {})

    def full(used: float, slots: float) -> str:
        return f"{used / slots:.0%}" if slots > 0 else ""

    rows = []
    for step, sec in timings.items():
        row = (step, f"{sec:.0f}", _hms(sec))
        rows.append(row + ((full(*busy[step]) if step in busy else "",) if busy else ()))
    if timings:
        total = float(sum(v for k, v in timings.items() if k not in beside))
        row = ("total", f"{total:.0f}", _hms(total))
        used = sum(u for u, _ in busy.values())
        rows.append(row + ((full(used, sum(s for _, s in busy.values())),) if busy else ()))
    header = ("Step", "Seconds", "h:mm:ss") + (("Training slots busy",) if busy else ())
    return Table(header, tuple(rows))


def runs_table(runs: Mapping[str, Any], score: str = "return") -> Table:
    """One row per training run: directory, episodes, timesteps, wall time, best validation.

    Args:
        runs: ``RunData``-like objects (``path``, ``summary``: a ``TrainResult`` or None,
            ``episodes``) by scheme.
        score: what the best validation is the best of (``study.score``).
    """
    rows = []
    for scheme in sorted(runs, key=scheme_rank):
        run = runs[scheme]
        s = run.summary
        n_ep = s.episodes if s is not None else len(run.episodes.get("episode", ()))
        rows.append((
            SCHEME_LABELS.get(scheme, scheme), str(run.path.name if scheme != "bo" else
                                                   f"{run.path.parent.name}/{run.path.name}"),
            _fmt(n_ep, 0), *(_fmt(getattr(s, k, None), d) for k, d in (
                ("timesteps", 0), ("wall_seconds", 0), ("best_validation", 1))),
            "yes" if s is not None else "no",
        ))
    return Table(("Scheme", "Run directory", "Episodes", "Timesteps", "Wall time (s)",
                  f"Best validation {score}", "Finished"), tuple(rows))
