"""``python -m bocurriculum``: the command line (:func:`bocurriculum.cli.main` pins the
numerics before anything loads NumPy or torch)."""

import sys

from bocurriculum.cli import main

sys.exit(main())
