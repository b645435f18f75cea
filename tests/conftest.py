import os
import tempfile

from bocurriculum import numerics

numerics.apply()  # first: the pins before NumPy and torch load (importing the package
# changes nothing: docs/numerics.md)

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")
# the dry run's cached throughput (study/estimate.py): the suite's own, not the user's
os.environ.setdefault("BOCURRICULUM_CACHE_DIR", tempfile.mkdtemp(prefix="bocurriculum-cache-"))
