"""The report's tables, as pure functions of loaded data.

Every table is a :class:`Table` (headers, rows of strings, a caption) that renders itself as
Markdown or HTML; the numbers behind it come from ``*_rows`` functions or from the
statistics of :mod:`bocurriculum.report.stats` (re-exported here: :func:`paired_bootstrap`,
:func:`paired_differences`, ...), so tests and other tools can use them directly.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import markdown

from bocurriculum.curriculum import PAPER_EPISODES, SPACES, Curriculum
from bocurriculum.report.labels import (
    SCHEME_LABELS,
    SCHEME_ORDER,
    bucket_names,
    fmt_signed,
    report_words,
    scheme_rank,
    set_label,
    set_roles,
)
from bocurriculum.report.stats import (
    COMPARISONS,
    PairedDifference,
    bootstrap_mean,
    bucket_rows,
    ordering_statement,
    pair_episodes,
    paired_bootstrap,
    paired_differences,
)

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


def runs_table(runs: Mapping[str, Any]) -> Table:
    """One row per training run: directory, episodes, timesteps, wall time, best validation.

    Args:
        runs: ``RunData``-like objects (``path``, ``summary``, ``episodes``) by scheme.
    """
    rows = []
    for scheme in sorted(runs, key=scheme_rank):
        run = runs[scheme]
        s = run.summary or {}
        n_ep = s.get("episodes", len(run.episodes.get("episode", ())))
        rows.append((
            SCHEME_LABELS.get(scheme, scheme), str(run.path.name if scheme != "bo" else
                                                   f"{run.path.parent.name}/{run.path.name}"),
            _fmt(n_ep, 0), _fmt(s.get("timesteps"), 0), _fmt(s.get("wall_seconds"), 0),
            _fmt(s.get("best_validation"), 1), "yes" if s else "no",
        ))
    return Table(("Scheme", "Run directory", "Episodes", "Timesteps", "Wall time (s)",
                  "Best validation return", "Finished"), tuple(rows))
