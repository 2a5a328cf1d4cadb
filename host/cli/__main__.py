"""`python -m host.cli`: the landfish command line."""

import sys

from host.cli import main

sys.exit(main())
