"""The package's layers: which part of ``bocurriculum`` may import which, checked against the
code's own imports, and drawn.

A *room* is a sub-package (``bocurriculum/search/``) or a top-level module
(``bocurriculum/seeds.py``). :data:`LAYERS` lists the rooms from the bottom up; a room may
import rooms of its own layer's left or of lower layers only, so the import graph has no
cycle and nothing imports upward. Every import counts, the ones inside functions included
(``if TYPE_CHECKING:`` blocks excepted: they never run).

    python scripts/layers.py                         # the check: exits 1 on a violation
    python scripts/layers.py --draw docs/layers.png  # the picture of docs/architecture.md

``tests/test_layers.py`` runs the check on the package and on a planted upward import.
"""

from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

#: The rooms from the bottom layer up; within a layer, a room may import those on its left.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("errors", "seeds", "presets", "schemes", "stats"),
    ("utils", "artefacts"),
    ("numerics", "executors"),
    ("search", "curriculum", "evaluation"),
    ("envs", "families"),
    ("config",),
    ("training",),
    ("report",),
    ("study",),
    ("cli",),
    ("__main__",),
)

#: What each layer is, for the picture and docs/architecture.md.
LAYER_NAMES = (
    "foundations: errors, seeds, presets, the scheme registry, statistics",
    "small helpers (atomic writes, logs); the study directory's layout and artefacts",
    "numerics and where trials run",
    "the optimiser; curricula and their spaces; evaluation sets",
    "the CarRacing env; env families (CarRacing's, the lander's)",
    "the validated config",
    "one training run",
    "the report (CarRacing's report hook too)",
    "the study's steps",
    "the command line",
    "python -m bocurriculum",
)

PACKAGE = "bocurriculum"


def rooms_of(src: Path) -> dict[str, list[Path]]:
    """The package's rooms and their files (``src`` holds the package folder)."""
    root = src / PACKAGE
    out: dict[str, list[Path]] = {}
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root)
        name = rel.parts[0].removesuffix(".py")
        if name == "__init__":
            continue  # the package's face: imports its rooms for the user
        out.setdefault(name, []).append(path)
    return out


def _runtime_nodes(tree: ast.AST):
    """The import nodes that run (those under ``if TYPE_CHECKING:`` left out)."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            stack.extend(node.orelse)
            continue
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        stack.extend(ast.iter_child_nodes(node))


def imports_of(path: Path, rooms: set[str]) -> set[tuple[str, int]]:
    """The rooms ``path`` imports, each with the line of one import."""
    out = set()
    for node in _runtime_nodes(ast.parse(path.read_text(), str(path))):
        names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                 else [node.module or ""])
        for name in names:
            parts = name.split(".")
            if parts[0] != PACKAGE:
                continue
            if len(parts) > 1:
                out.add((parts[1], node.lineno))
            else:  # from bocurriculum import x, y
                out |= {(a.name, node.lineno) for a in node.names if a.name in rooms}
    return {(r, line) for r, line in out if r in rooms}


def violations(src: Path) -> list[str]:
    """Every import that breaks :data:`LAYERS` (a room not listed is one too)."""
    rooms = rooms_of(src)
    rank = {room: (i, j) for i, layer in enumerate(LAYERS) for j, room in enumerate(layer)}
    out = [f"room {r!r} is in no layer of scripts/layers.py: add it to LAYERS"
           for r in rooms if r not in rank]
    for room, files in rooms.items():
        for path in files:
            for target, line in sorted(imports_of(path, set(rooms))):
                if target == room or room not in rank or target not in rank:
                    continue
                if rank[target] >= rank[room]:
                    rel = path.relative_to(src)
                    out.append(f"{rel}:{line}: {room} imports {target}, which is not below "
                               "it in LAYERS")
    return out


def edges(src: Path) -> set[tuple[str, str]]:
    """The room-to-room imports."""
    rooms = rooms_of(src)
    return {(room, t) for room, files in rooms.items() for p in files
            for t, _ in imports_of(p, set(rooms)) if t != room}


def draw(src: Path, out: Path) -> None:
    """The layers, their rooms (with their lines of code) and the imports between them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rooms = rooms_of(src)
    size = {r: sum(len(p.read_text().splitlines()) for p in fs) for r, fs in rooms.items()}
    pos = {}
    for i, layer in enumerate(LAYERS):
        for j, room in enumerate(layer):
            pos[room] = (j - (len(layer) - 1) / 2, i)
    fig, ax = plt.subplots(figsize=(9, 0.75 * len(LAYERS) + 1))
    for a, b in sorted(edges(src)):
        (x0, y0), (x1, y1) = pos[a], pos[b]
        ax.annotate("", xy=(x1, y1 + 0.22), xytext=(x0, y0 - 0.22),
                    arrowprops={"arrowstyle": "->", "color": "0.6", "lw": 0.7,
                                "shrinkA": 0, "shrinkB": 0})
    for room, (x, y) in pos.items():
        kind = "/" if rooms[room][0].name == "__init__.py" or len(rooms[room]) > 1 else ".py"
        ax.text(x, y, f"{room}{kind}\n{size.get(room, 0)} lines", ha="center", va="center",
                fontsize=8, bbox={"boxstyle": "round", "fc": "#e8f0fb", "ec": "#1f4e8c"})
    for i, name in enumerate(LAYER_NAMES):
        ax.text(3.1, i, name, ha="left", va="center", fontsize=7.5, color="0.35")
    ax.set_xlim(-3, 6.5)
    ax.set_ylim(-0.7, len(LAYERS) - 0.3)
    ax.axis("off")
    ax.set_title("bocurriculum's layers (arrows: imports, always downward)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--src", type=Path, default=Path(__file__).parents[1] / "src")
    parser.add_argument("--draw", type=Path, metavar="PNG", help="also draw the layers")
    args = parser.parse_args(argv)
    bad = violations(args.src)
    for line in bad:
        print(line)
    if args.draw:
        draw(args.src, args.draw)
        print(f"drawn: {args.draw}")
    if not bad:
        print(f"{len(rooms_of(args.src))} rooms in {len(LAYERS)} layers: every import goes "
              "down")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
