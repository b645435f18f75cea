"""``python -m bocurriculum``: the command line."""

import sys

from bocurriculum.cli import main

sys.exit(main())
