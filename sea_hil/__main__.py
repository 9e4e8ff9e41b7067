"""``python -m sea_hil``: the ``sea-hil`` command line."""

import sys

from sea_hil.cli import main

sys.exit(main())
