"""``python -m robotmpc``: the command line (`robotmpc.cli`)."""

import sys

from .cli import main

sys.exit(main())
