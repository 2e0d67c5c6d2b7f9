"""`python -m pipevision.cli`: the `pipevision` command."""

import sys

from pipevision.cli.main import main

sys.exit(main())
