"""`python -m pipevision`: the `pipevision` command (how the demo starts its processes)."""

import sys

from pipevision.cli.main import main

sys.exit(main())
