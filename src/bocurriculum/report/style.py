"""The report's one style: each scheme's colour, marker and label, and how every figure is made
and saved. Every figure of :mod:`~bocurriculum.report.figures` (the run-level ones of
:mod:`bocurriculum.stats` too) is drawn through these, so that a scheme looks the same in all
of them and no legend is cut off.

Colours and markers come from the scheme registry (:mod:`bocurriculum.schemes`); a curve that
is no scheme of the registry (a user's label) gets the next of
:data:`~bocurriculum.schemes.OTHER_COLORS`.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from bocurriculum.schemes import OTHER_COLORS, SCHEME_NAMES, SCHEMES, scheme_label
from bocurriculum.utils import atomic_path

DPI = 110
"""Resolution of every PNG figure."""
FONT_SIZE = 8
"""Font size of legends and small annotations."""
FALLBACK_COLOR = "#333333"


def color(scheme: str) -> str:
    """The scheme's colour (the registry's; dark grey for a name outside it)."""
    return SCHEMES[scheme].color if scheme in SCHEMES else FALLBACK_COLOR


def colors(names: Iterable[str]) -> dict[str, str]:
    """A colour for each of ``names``: the registry's for schemes, for any other name the
    next unused one of :data:`~bocurriculum.schemes.OTHER_COLORS` (so they stay apart)."""
    out, k = {}, 0
    for n in names:
        if n in SCHEMES:
            out[n] = SCHEMES[n].color
        else:
            out[n] = OTHER_COLORS[k % len(OTHER_COLORS)]
            k += 1
    return out


def marker(scheme: str) -> str:
    """The scheme's marker (``o`` for a name outside the registry)."""
    return SCHEMES[scheme].marker if scheme in SCHEMES else "o"


def label(scheme: str) -> str:
    """The scheme's name in the report."""
    return scheme_label(scheme)


def ordered(keys: Iterable[str]) -> list[str]:
    """``keys`` in the registry's (the report's) order; other names last."""
    return sorted(keys, key=lambda k: SCHEME_NAMES.index(k) if k in SCHEME_NAMES else 99)


def new_figure(figsize: tuple[float, float] = (7.0, 4.2)) -> Figure:
    """A figure on the Agg canvas (no display needed) with constrained layout, which makes
    room for legends placed ``outside`` the axes."""
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def new_axes(figsize: tuple[float, float] = (7.0, 4.2)) -> tuple[Figure, Any]:
    """A :func:`new_figure` with one axes."""
    fig = new_figure(figsize)
    return fig, fig.add_subplot(1, 1, 1)


def legend(ax, n_entries: int | None = None, **kwargs):
    """The axes' legend in the report's font size; with many entries (more than five) it goes
    below the plot in columns, where it cannot hide curves or run off the figure."""
    n = n_entries if n_entries is not None else len(ax.get_legend_handles_labels()[1])
    if n > 5:
        return ax.figure.legend(*ax.get_legend_handles_labels(), loc="outside lower center",
                                ncols=min(n, 3), fontsize=FONT_SIZE, frameon=False, **kwargs)
    return ax.legend(fontsize=FONT_SIZE, loc=kwargs.pop("loc", "best"), **kwargs)


def save_figure(fig: Figure, out_path: str | Path) -> Path:
    """Write ``fig`` as a PNG, atomically (a killed report leaves no half figure), with its
    bounding box grown to whatever it draws (no legend or label clipped)."""
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    if fig.get_layout_engine() is None:
        fig.tight_layout()
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI, bbox_inches="tight")
    return out
