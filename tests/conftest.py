import os
import tempfile

import bocurriculum  # noqa: F401  (first: it pins the numerics before NumPy and torch load)

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")
# the dry run's cached throughput (study/estimate.py): the suite's own, not the user's
os.environ.setdefault("BOCURRICULUM_CACHE_DIR", tempfile.mkdtemp(prefix="bocurriculum-cache-"))
