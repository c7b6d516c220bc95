"""``python -m olearm``: the ``olearm`` command line."""

import sys

from olearm.cli import main

sys.exit(main())
