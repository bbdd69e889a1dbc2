"""``python -m smartbeam``: the ``smartbeam`` command (smartbeam.cli)."""

import sys

from .cli import main

sys.exit(main())
