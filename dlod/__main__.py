"""``python -m dlod``: the same as the ``dlod`` command."""

import sys

from dlod.cli import main

sys.exit(main())
