"""`python -m uuv_hil` is the `uuv-hil` command."""

import sys

from uuv_hil.cli import main

sys.exit(main())
