"""The report's tables and statistics, as pure functions of loaded data.

Every table is a :class:`Table` (headers, rows of strings, a caption) that renders itself as
Markdown or HTML; the numbers behind it come from ``*_rows`` functions or from the
:class:`PairedDifference` records, so tests and other tools can use them directly.
"""

from __future__ import annotations

import html
import math
import re
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bocurriculum.curriculum import PAPER_EPISODES, Curriculum, get_setting
from bocurriculum.evaluation.metrics import EpisodeResult
from bocurriculum.evaluation.sets import EVAL_SETS

SCHEME_LABELS = {"default": "PPO-Default", "manual": "Manual curriculum", "bo": "BO curriculum"}
SCHEME_ORDER = ("default", "manual", "bo")
COMPARISONS = (("bo", "manual"), ("bo", "default"), ("manual", "default"))
"""Paired comparisons ``(first, second)``: differences are ``first - second``."""

METRICS = ("return_mean", "collision_ratio", "tiles_visited", "grass_fraction", "collisions",
           "lap_rate")


def _paper(ret, std, ratio, tiles, grass, coll) -> dict[str, float | None]:
    return {"return_mean": ret, "return_std": std, "collision_ratio": ratio,
            "tiles_visited": tiles, "grass_fraction": grass, "collisions": coll, "lap_rate": None}


PAPER_TABLE1: dict[str, dict[tuple[str, str], dict[str, float | None]]] = {
    "both": {  # Table I
        ("default", "easy"): _paper(422, 185, 0.166, 168, 0.322, 1.002),
        ("default", "hard"): _paper(368, 181, 0.185, 159, 0.343, 1.514),
        ("manual", "hard"): _paper(667, 167, 0.055, 230, 0.082, 0.454),
        ("bo", "hard"): _paper(696, 113, 0.133, 248, 0.032, 1.088),
    },
    "turn_rate": {  # appendix table, psi = [kappa]; p = 0, no obstacle metrics
        ("default", "easy"): _paper(724, 283, None, 238, 0.168, None),
        ("default", "hard"): _paper(667, 305, None, 221, 0.227, None),
        ("manual", "hard"): _paper(682, 121, None, 227, 0.157, None),
        ("bo", "hard"): _paper(793, 118, None, 259, 0.042, None),
    },
    "obstacles": {  # appendix table, psi = [p]
        ("default", "easy"): _paper(422, 185, 0.166, 168, 0.322, 1.002),
        ("default", "hard"): _paper(386, 179, 0.183, 163, 0.336, 1.418),
        ("manual", "hard"): _paper(664, 134, 0.120, 236, 0.031, 0.932),
        ("bo", "hard"): _paper(696, 200, 0.105, 245, 0.125, 0.84),
    },
}
"""The paper's Table I (and its appendix analogues) by setting and ``(scheme, role)``, where
``role`` is ``easy`` or ``hard``. Averages over 500 test episodes, one training seed."""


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
        """An HTML ``<table>`` with the caption as ``<caption>``."""
        esc = html.escape
        out = ["<table>"]
        if self.caption:
            out.append(f"<caption>{esc(self.caption)}</caption>")
        out.append("<thead><tr>" + "".join(f"<th>{esc(h)}</th>" for h in self.headers)
                   + "</tr></thead><tbody>")
        for row in self.rows:
            out.append("<tr>" + "".join(f"<td>{esc(str(v))}</td>" for v in row) + "</tr>")
        out.append("</tbody></table>")
        return "\n".join(out)


def _fmt(value: Any, digits: int) -> str:
    if value is None:
        return "–"
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value)
    return "–" if math.isnan(v) else f"{v:.{digits}f}"


def _signed(value: float, digits: int = 1) -> str:
    return f"{value:+.{digits}f}"


# ------------------------------------------------------------------------- sets, labels
def set_roles(setting: str) -> dict[str, str]:
    """Names of the evaluation sets of a setting by role: ``easy``, ``hard``, ``bucket1..5``.

    Uses :data:`bocurriculum.evaluation.sets.SETTING_SETS` (``kappa_hard`` for ``turn_rate``,
    ...); the generic names ``easy``, ``hard``, ``bucketN`` are accepted for every setting.
    """
    from bocurriculum.evaluation import sets

    roles = {"easy": "easy", "hard": "hard", **{f"bucket{i}": f"bucket{i}" for i in range(1, 6)}}
    known = getattr(sets, "SETTING_SETS", {}).get(setting)
    if known is not None:
        roles[known.easy] = "easy"
        roles[known.hard] = "hard"
        for i, name in enumerate(known.buckets):
            roles[name] = f"bucket{i + 1}"
    return roles


def _role(set_name: str, setting: str) -> str | None:
    return set_roles(setting).get(set_name)


def set_label(set_name: str, setting: str = "both") -> str:
    """Display name of an evaluation set: ``Easy``, ``Hard``, ``Hard (stochastic policy)``,
    ``Level 3 [0.51, 0.09]``."""
    if set_name.endswith("_stochastic"):
        return f"{set_label(set_name[: -len('_stochastic')], setting)} (stochastic policy)"
    role = _role(set_name, setting)
    if role in ("easy", "hard"):
        return role.capitalize()
    if role is not None and role.startswith("bucket"):
        params = EVAL_SETS[set_name].params[0] if set_name in EVAL_SETS else None
        psi = f" [{params[0]:.2f}, {params[1]:.2f}]" if params else ""
        return f"Level {role[len('bucket'):]}{psi}"
    return set_name


def bucket_names(names: Sequence[str], setting: str = "both") -> list[str]:
    """The difficulty-bucket sets among ``names``, from easiest to hardest."""
    roles = set_roles(setting)
    found = [(roles[n], n) for n in names if roles.get(n, "").startswith("bucket")]
    return [n for _, n in sorted(found)]


def _set_rank(set_name: str, setting: str) -> tuple[int, int, str]:
    base = set_name[: -len("_stochastic")] if set_name.endswith("_stochastic") else set_name
    rank = {"easy": 0, "hard": 1}.get(_role(base, setting) or "", 2)
    return (rank, int(set_name != base), set_name)


def _scheme_rank(scheme: str) -> int:
    return SCHEME_ORDER.index(scheme) if scheme in SCHEME_ORDER else len(SCHEME_ORDER)


# ------------------------------------------------------------------------------ Table I
def table1_rows(eval_summary: Mapping[str, Mapping[str, Mapping[str, float]]],
                setting: str = "both") -> list[dict[str, Any]]:
    """Rows of Table I: this run's summaries (all non-bucket sets) and the paper's numbers.

    Args:
        eval_summary: ``{scheme: {set_name: summary}}``, summaries as
            :func:`bocurriculum.evaluation.metrics.summarize` returns.
        setting: the curriculum setting, which picks the paper's reference table.

    Returns:
        Dicts with ``scheme``, ``set``, ``source`` (``"this run"`` or ``"paper"``),
        ``episodes`` and the keys of :data:`METRICS` plus ``return_std`` (None where unknown),
        ordered by scheme, then set, each run row followed by the paper's row when it has one.
    """
    paper = PAPER_TABLE1.get(setting, {})
    entries = [(scheme, name) for scheme, sets in eval_summary.items() for name in sets
               if not (_role(name, setting) or "").startswith("bucket")]
    entries.sort(key=lambda e: (_scheme_rank(e[0]), _set_rank(e[1], setting)))
    rows: list[dict[str, Any]] = []
    for scheme, name in entries:
        s = eval_summary[scheme][name]
        rows.append({"scheme": scheme, "set": name, "source": "this run",
                     "episodes": s.get("episodes"), "return_std": s.get("return_std"),
                     **{k: s.get(k) for k in METRICS}})
        ref = paper.get((scheme, _role(name, setting) or ""))
        if ref is not None:
            rows.append({"scheme": scheme, "set": name, "source": "paper", "episodes": 500, **ref})
    return rows


def table1(eval_summary: Mapping[str, Mapping[str, Mapping[str, float]]],
           setting: str = "both") -> Table:
    """Table I of the paper for this run, the paper's numbers in the row below each of ours."""
    rows = []
    for r in table1_rows(eval_summary, setting):
        ret = ("–" if r["return_mean"] is None
               else f"{_fmt(r['return_mean'], 0)} ± {_fmt(r['return_std'], 0)}")
        rows.append((
            SCHEME_LABELS.get(r["scheme"], r["scheme"]), set_label(r["set"], setting),
            r["source"], _fmt(r["episodes"], 0), ret, _fmt(r["collision_ratio"], 3),
            _fmt(r["tiles_visited"], 1), _fmt(r["grass_fraction"], 3), _fmt(r["collisions"], 3),
            _fmt(r["lap_rate"], 2),
        ))
    return Table(
        ("Training scheme", "Test setting", "Source", "Episodes", "Average reward",
         "Collision/obstacle ratio", "Tiles visited", "Time on grass", "Collisions",
         "Lap completion"),
        tuple(rows),
        "Average reward: mean ± std over the test episodes. Time on grass: fraction of steps "
        "with no wheel on the road. Collisions: per episode. Lap completion: fraction of "
        "episodes that finished the lap (not reported by the paper). Paper rows: 500 "
        "episodes, the paper's own numbers.",
    )


# ----------------------------------------------------------------------------- Table II
def table2(curricula: Mapping[str, Curriculum | None], setting: str = "both") -> Table:
    """Table II: the manual and BO curricula as episode ranges per psi, with the paper's.

    Args:
        curricula: ``{"manual": ..., "bo": ...}``; missing or None entries give ``–`` cells.
        setting: the curriculum setting (gives the paper's ranges, for 1000 episodes).
    """
    setting_obj = get_setting(setting)
    paper = {
        "manual": setting_obj.curriculum(setting_obj.manual, PAPER_EPISODES),
        "bo": setting_obj.curriculum(setting_obj.paper_bo, PAPER_EPISODES),
    }
    ours = {k: curricula.get(k) for k in ("manual", "bo")}
    reference = ours["manual"] or ours["bo"] or paper["manual"]
    columns = [ours["manual"], ours["bo"], paper["manual"], paper["bo"]]
    n = max(len(c.stages) for c in columns if c is not None)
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


# --------------------------------------------------------------------- paired bootstrap
def _generator(seed: int | np.random.Generator) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer or a numpy Generator; got {seed!r}")
    return np.random.default_rng(int(seed))


def bootstrap_mean(x: Sequence[float] | np.ndarray, n_boot: int = 10_000,
                   seed: int | np.random.Generator = 0) -> tuple[float, float, float]:
    """Mean of ``x`` with a percentile-bootstrap 95% confidence interval.

    Args:
        x: the sample, at least one finite value.
        n_boot: bootstrap resamples (>= 1).
        seed: seed or generator of the resampling.

    Returns:
        ``(mean, lo, hi)``.

    Raises:
        ValueError: on an empty or non-finite sample or ``n_boot < 1``.
    """
    x = np.asarray(x, dtype=float).ravel()
    if x.size == 0:
        raise ValueError("the sample is empty; bootstrap needs at least one value")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"the sample must be finite; got {int(np.sum(~np.isfinite(x)))} NaN/inf")
    if isinstance(n_boot, bool) or not isinstance(n_boot, (int, np.integer)) or n_boot < 1:
        raise ValueError(f"n_boot must be an integer >= 1; got {n_boot!r}")
    rng = _generator(seed)
    n = x.size
    means = np.empty(int(n_boot))
    chunk = max(1, 2_000_000 // n)  # bounds memory at ~16 MB of indices
    for s in range(0, int(n_boot), chunk):
        e = min(int(n_boot), s + chunk)
        means[s:e] = x[rng.integers(0, n, size=(e - s, n))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(x.mean()), float(lo), float(hi)


def paired_bootstrap(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray,
                     n_boot: int = 10_000, seed: int | np.random.Generator = 0
                     ) -> tuple[float, float, float]:
    """Mean paired difference ``a - b`` with a percentile-bootstrap 95% CI.

    Episode ``k`` of ``a`` and of ``b`` must be the same test episode (same track seed and
    psi); the episodes are resampled with replacement as pairs.

    Args:
        a, b: per-episode values of two policies, same length.
        n_boot: bootstrap resamples (>= 1).
        seed: seed or ``np.random.Generator``; the same seed gives the same interval.

    Returns:
        ``(mean_diff, lo, hi)``.

    Raises:
        ValueError: if the lengths differ, a sample is empty or not finite, or ``n_boot < 1``.
    """
    a = np.asarray(a, dtype=float).ravel()
    b = np.asarray(b, dtype=float).ravel()
    if a.shape != b.shape:
        raise ValueError(
            f"paired samples must have the same length (one value per shared test episode); "
            f"got {a.size} and {b.size}"
        )
    return bootstrap_mean(a - b, n_boot, seed)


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
    def verdict(self) -> str:
        """``first better``, ``second better`` (the CI excludes 0) or ``not resolved``."""
        if self.lo > 0:
            return f"{SCHEME_LABELS.get(self.first, self.first)} higher"
        if self.hi < 0:
            return f"{SCHEME_LABELS.get(self.second, self.second)} higher"
        return "not resolved (CI contains 0)"


def pair_episodes(a: Sequence[EpisodeResult], b: Sequence[EpisodeResult]
                  ) -> tuple[list[EpisodeResult], list[EpisodeResult]]:
    """The episodes of ``a`` and ``b`` that are the same test episode, in ``a``'s order.

    Episodes match on (seed, turn_rate, obstacle_prob).
    """
    def key(r: EpisodeResult) -> tuple[int, float, float]:
        return (r.seed, round(r.turn_rate, 6), round(r.obstacle_prob, 6))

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
        base = name[: -len("_stochastic")] if name.endswith("_stochastic") else name
        role = _role(base, setting) or ""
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


def paired_table(diffs: Sequence[PairedDifference], setting: str = "both",
                 n_boot: int | None = None) -> Table:
    """The paired differences as a table (one row per set and comparison)."""
    rows = tuple(
        (set_label(d.set_name, setting),
         f"{SCHEME_LABELS.get(d.first, d.first)} − {SCHEME_LABELS.get(d.second, d.second)}",
         str(d.n), _signed(d.mean_diff), f"[{_signed(d.lo)}, {_signed(d.hi)}]", d.verdict)
        for d in diffs
    )
    metric = diffs[0].metric if diffs else "episode_return"
    boot = f"{n_boot} " if n_boot else ""
    return Table(
        ("Test setting", "Difference", "Paired episodes", "Mean difference", "95% CI", "Verdict"),
        rows,
        f"Differences of {metric} on the very same test episodes (track seed and ψ); 95% "
        f"percentile-bootstrap intervals over {boot}resamples of the episodes.",
    )


def ordering_statement(diffs: Sequence[PairedDifference], set_name: str = "hard") -> str:
    """Whether the paper's ordering BO ≥ manual > default holds on ``set_name``, from the CIs.

    ``BO ≥ manual`` holds unless the BO − manual interval lies entirely below 0 (it is
    *shown* better when the interval lies above 0); ``manual > default`` holds when the
    manual − default interval lies above 0.
    """
    by = {(d.first, d.second): d for d in diffs if d.set_name == set_name}
    bm, md, bd = by.get(("bo", "manual")), by.get(("manual", "default")), by.get(("bo", "default"))
    if bm is None or md is None:
        missing = [n for n, d in (("BO − manual", bm), ("manual − default", md)) if d is None]
        return (f"The paper's ordering BO ≥ manual > default on the {set_name} set cannot be "
                f"checked: no paired results for {' and '.join(missing)}.")

    def ci(d: PairedDifference) -> str:
        return f"{_signed(d.mean_diff)} [{_signed(d.lo)}, {_signed(d.hi)}] over {d.n} episodes"

    if bm.lo > 0:
        first = f"BO ≥ manual holds, and BO is higher beyond the interval (BO − manual {ci(bm)})"
    elif bm.hi < 0:
        first = f"BO ≥ manual does not hold: manual is higher (BO − manual {ci(bm)})"
    else:
        lead = "BO" if bm.mean_diff >= 0 else "manual"
        first = (f"BO ≥ manual is not contradicted, but the interval contains 0, so the data "
                 f"do not resolve the order (BO − manual {ci(bm)}; point estimate favours {lead})")
    if md.lo > 0:
        second = f"manual > default holds (manual − default {ci(md)})"
    elif md.hi < 0:
        second = f"manual > default does not hold: default is higher (manual − default {ci(md)})"
    else:
        second = (f"manual > default is not established: the interval contains 0 "
                  f"(manual − default {ci(md)})")
    holds = bm.hi >= 0 and md.lo > 0
    verdict = "holds" if holds else "does not hold"
    text = (f"On the {set_name} set the paper's ordering BO ≥ manual > default {verdict} in "
            f"this run: {first}; {second}.")
    if bd is not None:
        text += f" For reference, BO − default is {ci(bd)}."
    return text


# --------------------------------------------------------------------- buckets (Fig. 3)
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
    for scheme in sorted({s for s, _ in eval_episodes}, key=_scheme_rank):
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
        "Mean test return per difficulty level (ψ = [κ, p]), bootstrap 95% CI in brackets.",
    )


# ------------------------------------------------------------------------------ trials
def _point(point: Sequence[int]) -> str:
    return "[" + ", ".join(str(int(v)) for v in point) + "]"


def trial_rows(trials: Sequence[Any]) -> list[dict[str, Any]]:
    """Trials as dicts: ``id, phase, point, objective, status, duration, attempts, error``."""
    return [
        {"id": t.id, "phase": t.phase, "point": list(t.point), "objective": t.objective,
         "status": t.status, "duration": t.duration, "attempts": t.attempts,
         "reevaluation": (t.metrics or {}).get("reevaluation"), "error": t.error}
        for t in trials
    ]


def trials_table(trials: Sequence[Any], best_id: int | None = None) -> Table:
    """All BO trials (warm-up and BO) with their objectives.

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
        if isinstance(r["reevaluation"], (int, float)):
            note.append(f"re-evaluated {r['reevaluation']:.1f}")
        if r["status"] != "done" and r["error"]:
            note.append(re.sub(r"\s+", " ", str(r["error"]))[:80])
        rows.append((str(r["id"]), r["phase"], _point(r["point"]), _fmt(r["objective"], 1),
                     r["status"], _fmt(r["duration"], 0), str(r["attempts"]), "; ".join(note)))
    return Table(
        ("Trial", "Phase", "Changepoints", "Objective", "Status", "Duration (s)", "Attempts",
         "Note"),
        tuple(rows),
        "Objective: the search's score of the trial's training run on validation episodes "
        "(never test episodes); higher is better.",
    )


# ------------------------------------------------------------------------ what ran
def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def timings_table(timings: Mapping[str, float]) -> Table:
    """Wall-clock time per pipeline step, plus the total."""
    rows = [(step, f"{sec:.0f}", _hms(sec)) for step, sec in timings.items()]
    if timings:
        total = float(sum(timings.values()))
        rows.append(("total", f"{total:.0f}", _hms(total)))
    return Table(("Step", "Seconds", "h:mm:ss"), tuple(rows))


def runs_table(runs: Mapping[str, Any]) -> Table:
    """One row per training run: directory, episodes, timesteps, wall time, best validation.

    Args:
        runs: ``RunData``-like objects (``path``, ``summary``, ``episodes``) by scheme.
    """
    rows = []
    for scheme in sorted(runs, key=_scheme_rank):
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
