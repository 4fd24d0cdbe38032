"""``python -m treehound`` is the same as the ``treehound`` command."""

import sys

from treehound.cli import main

sys.exit(main())
