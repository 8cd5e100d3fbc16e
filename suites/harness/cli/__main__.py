"""``python -m suites.harness.cli`` is ``geomint``."""

import sys

from suites.harness.cli import main

sys.exit(main())
