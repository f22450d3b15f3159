"""``python -m reatool.cli``: the same as the ``reatool`` command."""

import sys

from reatool.cli import main

sys.exit(main())
