"""``python -m trajrisk.cli``."""

import sys

from . import main

sys.exit(main())
