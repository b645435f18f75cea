"""The CarRacing family's part of the report: the paper's Table I (with the paper's own
numbers for each setting), Figure 1 (sample tracks), the paper's reference, its curricula
beside this run's in Table II, its ordering BO ≥ manual > default, its figure numbers and the
words of a racing domain (tracks, ψ = [κ, p]). The report calls them through the family's
``report`` hook (:data:`REPORT`, named ``"bocurriculum.report.carracing:REPORT"`` in
:mod:`bocurriculum.families.carracing`, loaded only when a report is built); every other table
and figure is the package's own, in words of no domain.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from bocurriculum.errors import ConfigError
from bocurriculum.report import style
from bocurriculum.report.labels import (
    SCHEME_LABELS,
    scheme_rank,
    set_label,
    set_rank,
    set_role,
    set_roles,
)
from bocurriculum.report.tables import Table, _fmt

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
               if not (set_role(name, setting) or "").startswith("bucket")]
    entries.sort(key=lambda e: (scheme_rank(e[0]), set_rank(e[1], setting)))
    rows: list[dict[str, Any]] = []
    for scheme, name in entries:
        s = eval_summary[scheme][name]
        rows.append({"scheme": scheme, "set": name, "source": "this run",
                     "episodes": s.get("episodes"), "return_std": s.get("return_std"),
                     **{k: s.get(k) for k in METRICS}})
        ref = paper.get((scheme, set_role(name, setting) or ""))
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
    modes = sorted({str(s["mode"]) for sets in eval_summary.values() for name, s in sets.items()
                    if "mode" in s and not name.endswith("_stochastic")})
    policy = f" Policy actions: {', '.join(modes)} unless marked stochastic." if modes else ""
    return Table(
        ("Training scheme", "Test setting", "Source", "Episodes", "Average reward",
         "Collision/obstacle ratio", "Tiles visited", "Time on grass", "Collisions",
         "Lap completion"),
        tuple(rows),
        "Average reward: mean ± std over the test episodes. Time on grass: fraction of steps "
        "with no wheel on the road. Collisions: per episode. Lap completion: fraction of "
        "episodes that finished the lap (not reported by the paper). Paper rows: 500 "
        "episodes, the paper's own numbers." + policy,
    )


# ---------------------------------------------------------------------------- Figure 1
def _track_scene(turn_rate: float, obstacle_prob: float, seed: int):
    """Polygons and colours of the track of ``seed``, which of them are obstacles, tile count."""
    import gymnasium as gym

    from bocurriculum.envs import ENV_ID

    env = gym.make(ENV_ID, obs_type="state", turn_rate=turn_rate, obstacle_prob=obstacle_prob)
    try:
        env.reset(seed=int(seed))
        u = env.unwrapped
        polygons = np.array(u.scene_polygons, dtype=float)
        colors = np.array(u.scene_colors)
        # the env appends one polygon per obstacle after all road and kerb polygons
        is_obstacle = np.zeros(len(polygons), dtype=bool)
        if len(u.obstacles):
            is_obstacle[-len(u.obstacles):] = True
        return polygons, colors, is_obstacle, len(u.track)
    finally:
        env.close()


def _draw_track(ax, polygons: np.ndarray, colors: np.ndarray, is_obstacle: np.ndarray,
                pixels: int) -> None:
    """The track in world coordinates (metres), framed on its bounding box; obstacles are
    outlined in black so that they stand out from the red and white kerbs."""
    from matplotlib.collections import PolyCollection

    points = polygons.reshape(-1, 2)
    centre = (points.min(axis=0) + points.max(axis=0)) / 2
    half = float((points.max(axis=0) - points.min(axis=0)).max()) / 2 * 1.08
    shifted = polygons - centre
    try:
        from bocurriculum.envs.render import render_track_map
    except ImportError:  # the fast renderer is optional: draw every polygon with matplotlib
        ax.set_facecolor(np.array([102, 204, 102]) / 255)
        ax.add_collection(PolyCollection(shifted, facecolors=np.asarray(colors) / 255.0,
                                         edgecolors="none"))
    else:
        image = render_track_map(shifted, colors, (pixels, pixels), extent=half)
        ax.imshow(image, extent=(-half, half, -half, half), interpolation="antialiased")
    if is_obstacle.any():
        ax.add_collection(PolyCollection(shifted[is_obstacle],
                                         facecolors=np.asarray(colors[is_obstacle]) / 255.0,
                                         edgecolors="black", linewidths=0.8))
    ax.set_xlim(-half, half)
    ax.set_ylim(-half, half)
    ax.set_aspect("equal")


def plot_tracks(turn_rates: Sequence[float], obstacle_probs: Sequence[float],
                seeds: Sequence[int], out_path: str | Path, *, pixels: int = 500) -> Path:
    """Figure 1: top-down maps of sample tracks, one row per ψ and one column per seed.

    Args:
        turn_rates: κ of each row.
        obstacle_probs: p of each row (as many as ``turn_rates``).
        seeds: track seeds, one column each.
        out_path: the PNG to write.
        pixels: side of each map in pixels.

    Returns:
        ``out_path`` as a Path.

    Raises:
        ConfigError: (a ``ValueError``) if ``turn_rates`` and ``obstacle_probs`` differ in
            length, a list is empty, or a parameter is out of the environment's range.
    """
    turn_rates, obstacle_probs, seeds = list(turn_rates), list(obstacle_probs), list(seeds)
    if len(turn_rates) != len(obstacle_probs):
        raise ConfigError(
            f"turn_rates and obstacle_probs give one ψ per row and must have the same length; "
            f"got {len(turn_rates)} and {len(obstacle_probs)}"
        )
    if not turn_rates or not seeds:
        raise ConfigError("plot_tracks needs at least one ψ (turn rate, obstacle prob) and one "
                          "seed")
    rows, cols = len(turn_rates), len(seeds)
    fig = style.new_figure(figsize=(2.9 * cols, 3.1 * rows))
    axes = np.atleast_2d(fig.subplots(rows, cols, squeeze=False))
    for r, (k, p) in enumerate(zip(turn_rates, obstacle_probs)):
        for c, seed in enumerate(seeds):
            polygons, colors, is_obstacle, n_tiles = _track_scene(k, p, seed)
            ax = axes[r, c]
            _draw_track(ax, polygons, colors, is_obstacle, pixels)
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"ψ = [{k:.2f}, {p:.2f}], seed {seed}\n"
                         f"{n_tiles} tiles, {int(is_obstacle.sum())} obstacles", fontsize=9)
    return style.save_figure(fig, out_path)


# ---------------------------------------------------------------------------- Figure 2


# ----------------------------------------------------------------------------- the hook
class CarRacingReport:
    """The report hook of the CarRacing family (``EnvFamily.report``); its words are the
    ones :data:`bocurriculum.report.labels.GENERIC_WORDS` gives a family without them."""

    title = "Table I: test results"
    reference = ("Banerjee et al. (2023), Bayesian optimization of curricula for robust "
                 "racing (Tables I-II, Figures 1-3)")
    curricula_title = "Table II: curricula"
    paper_curricula = True  # the paper's manual and BO ranges beside this run's
    symbols = "[κ, p]"
    same_episodes = "the same tracks"
    episode_key = "track seed and ψ"
    video_caption = "The BO agent on a hard test track."
    figure_numbers: ClassVar[dict[str, tuple[str, str]]] = {
        "training": ("Figure 2 left (training return)", "Figure 2 (left)"),
        "validation": ("Figure 2 right (validation return)", "Figure 2 (right)"),
        "buckets": ("Figure 3 (difficulty levels)", "Figure 3"),
    }

    def ordering(self, diffs, set_name: str) -> tuple[str, str]:
        """The section on the paper's ordering BO ≥ manual > default on ``set_name``:
        ``(heading, paragraph)``."""
        from bocurriculum.report.tables import ordering_statement

        return "Does the paper's ordering hold?", ordering_statement(diffs, set_name)

    def tables(self, eval_summary, setting: str) -> list[Table]:
        """Table I in place of the package's generic results table."""
        return [table1(eval_summary, setting)]

    def figures(self, add, setting: str, track_seeds: Sequence[int]) -> None:
        """Figure 1: sample tracks of the easy set and the hardest level, ``add(name, what,
        caption, draw)`` each."""
        if not track_seeds:
            return
        from bocurriculum.families.carracing import EVAL_SETS

        roles = {v: k for k, v in set_roles(setting).items() if k in EVAL_SETS}
        easy = EVAL_SETS[roles.get("easy", "easy")].params[0]
        hard = EVAL_SETS[roles.get("bucket5", "bucket5")].params[0]
        add("tracks", "Figure 1 (sample tracks)",
            f"Figure 1: sample tracks for the easy ψ = [{easy[0]:.2f}, {easy[1]:.2f}] (top) "
            f"and the hardest ψ = [{hard[0]:.2f}, {hard[1]:.2f}] (bottom); obstacles "
            "are outlined in black (red and white stripes are kerbs).",
            lambda p: plot_tracks([easy[0], hard[0]], [easy[1], hard[1]], list(track_seeds), p))


REPORT = CarRacingReport()
