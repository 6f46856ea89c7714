"""`python -m cosim.sweep SPEC ...`: the same as `cosim sweep`."""

import sys

from cosim.sweep.cli import main

sys.exit(main())
