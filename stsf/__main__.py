"""`python -m stsf` is the `stsf` command."""

import sys

from stsf.benchmarks.cli import main

sys.exit(main())
