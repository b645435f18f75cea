"""Recompute the paired verdicts of a study from its report's per-seed run scores.

docs/results.md reports studies whose directories did not survive their machine; their
reports keep the table "Run scores (mean hard test return) per training seed". This script
reads that table and recomputes every paired comparison with ``bocurriculum.stats`` (the
estimand, the primary comparison and the Holm adjustment of the others), printing a Markdown
table. The scores in the table are rounded to 0.1, so a recomputed interval can differ from
one computed on the full-precision scores in its last digit.

    python scripts/verdicts.py docs/results/gate-harder/report.md --pairs all
    python scripts/verdicts.py docs/results/gate-harder/report.md --schemes default,manual,hard \
        --pairs all --estimand mean
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

from bocurriculum import numerics

numerics.apply()  # the pins before NumPy loads (importing bocurriculum pins nothing)
from bocurriculum.report.labels import SCHEME_LABELS
from bocurriculum.stats import compare_family

CAPTION = "Run scores (mean"


def read_scores(report: Path) -> dict[str, dict[int, float]]:
    """``{scheme: {seed: run score}}`` from the report's per-seed table."""
    lines = report.read_text().splitlines()
    end = next((i for i, line in enumerate(lines) if line.startswith(f"*{CAPTION}")), None)
    if end is None:
        raise SystemExit(f"{report}: no '{CAPTION} ...' table")
    start = end - 1
    while start > 0 and lines[start - 1].startswith("|"):
        start -= 1
    rows = [[c.strip() for c in line.strip().strip("|").split("|")]
            for line in lines[start:end] if line.startswith("|")]
    header, body = rows[0], rows[2:]
    seeds = [int(h.split()[-1]) for h in header[1:]]
    by_label = {v: k for k, v in SCHEME_LABELS.items()}
    out = {}
    for row in body:
        scheme = by_label.get(row[0], row[0])
        out[scheme] = {s: float(v) for s, v in zip(seeds, row[1:]) if v not in ("–", "")}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("report", type=Path)
    p.add_argument("--schemes", help="comma-separated subset (default: every scheme)")
    p.add_argument("--pairs", choices=("all", "reference"), default="reference",
                   help="the family: every pair of schemes, or the reference against the rest")
    p.add_argument("--reference", help="for --pairs reference (default: the first scheme)")
    p.add_argument("--primary", help="A,B: the primary comparison A - B (default: none, "
                                     "every comparison Holm-adjusted)")
    p.add_argument("--estimand", choices=("median", "mean"), default="median")
    args = p.parse_args(argv)
    scores = read_scores(args.report)
    if args.schemes:
        scores = {k: scores[k] for k in args.schemes.split(",")}
    names = list(scores)
    if args.pairs == "all":
        pairs = list(itertools.combinations(names, 2))
    else:
        ref = args.reference or names[0]
        pairs = [(ref, n) for n in names if n != ref]
    primary = tuple(args.primary.split(",")) if args.primary else None
    if primary and primary not in pairs:
        pairs.insert(0, primary)
    family = compare_family(scores, pairs, primary, estimand=args.estimand)
    print(f"{args.estimand} estimand, {len(family)} comparisons"
          + (f", primary {primary[0]} - {primary[1]}" if primary else ", none primary"))
    print("| comparison | role | seeds | difference [CI] | coverage | mean difference | "
          "p | p (Holm) | P(first wins a seed) [95% CI] | verdict |")
    print("|---|---|---:|---|---:|---:|---:|---:|---|---|")
    for a, b, c, first in family:
        role = "primary" if first else ("Holm" if c.p_adjusted is not None else "single")
        adj = "" if c.p_adjusted is None else f"{c.p_adjusted:.3f}"
        print(f"| {SCHEME_LABELS.get(a, a)} − {SCHEME_LABELS.get(b, b)} | {role} | {c.n} | "
              f"{c.formatted(1)} | {c.coverage:.1%} | {c.mean_difference:+.1f} | "
              f"{c.p_value:.3f} | {adj} | {c.formatted_improvement(2)} | {c.verdict} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
