"""`python -m crashval`: the same command as `crashval`."""

import sys

from .cli import main

sys.exit(main())
