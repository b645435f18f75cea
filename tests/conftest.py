import os

import bocurriculum  # noqa: F401  (first: it pins the numerics before NumPy and torch load)

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")
