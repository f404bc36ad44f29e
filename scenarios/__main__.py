"""``python -m scenarios``: the ``bearing-slam`` command line."""

import sys

from scenarios.cli import main

sys.exit(main())
