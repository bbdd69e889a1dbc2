"""``python -m smartbeam.cli``: the ``smartbeam`` command."""

import sys

from .app import main

sys.exit(main())
