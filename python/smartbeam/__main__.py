"""``python -m smartbeam``: the ``smartbeam`` command (smartbeam.cli)."""

import sys

from .cli.app import main

sys.exit(main())
