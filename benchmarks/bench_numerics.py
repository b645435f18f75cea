"""The cost of portable numerics (bocurriculum.numerics): the same training run in
``portable`` and in ``native`` mode, state and pixel observations.

Each round trains ``bocurriculum train --scheme default`` in a fresh process per mode (the
pins must precede the imports), alternating the modes, and reads the run's own training time
(``wall_seconds`` of its summary, which excludes start-up). The ratio is the median of the
per-round ratios native / portable time (machine noise hits both alike); above 1 means
portable is slower.

    python benchmarks/bench_numerics.py [--rounds 3] [--state-episodes 40] [--pixel-episodes 8]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path


def one_run(preset: str, episodes: int, mode: str, tmp: Path, tag: str) -> float:
    cfg = tmp / f"{tag}.toml"
    cfg.write_text(f'[train]\nepisodes = {episodes}\nnumerics = "{mode}"\neval_every = 1000\n'
                   'checkpoint_every = 1000\n')
    out = tmp / tag
    subprocess.run([sys.executable, "-m", "bocurriculum", "train", "--scheme", "default",
                    "--preset", preset, "--config", str(cfg), "--out", str(out), "--quiet"],
                   check=True, capture_output=True, text=True)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["fingerprint"]["numerics"] == mode, summary["fingerprint"]
    return float(summary["wall_seconds"]), int(summary["timesteps"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--state-episodes", type=int, default=40)
    ap.add_argument("--pixel-episodes", type=int, default=8)
    args = ap.parse_args()
    cases = [("state (quick preset)", "quick", args.state_episodes),
             ("pixels (pixels preset)", "pixels", args.pixel_episodes)]
    print("| observation | timesteps | portable s | native s | portable / native |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="bench-numerics-") as t:
        tmp = Path(t)
        for label, preset, episodes in cases:
            times = {"portable": [], "native": []}
            steps = 0
            for r in range(args.rounds):
                order = ("portable", "native") if r % 2 == 0 else ("native", "portable")
                for mode in order:
                    sec, steps = one_run(preset, episodes, mode, tmp, f"{preset}-{mode}-{r}")
                    times[mode].append(sec)
            ratio = statistics.median(p / n for p, n in zip(times["portable"], times["native"]))
            print(f"| {label} | {steps} | {statistics.median(times['portable']):.1f} | "
                  f"{statistics.median(times['native']):.1f} | {ratio:.2f} |", flush=True)


if __name__ == "__main__":
    main()
