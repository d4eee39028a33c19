"""`python -m darlei` runs the command line."""

import sys

from darlei.cli import main

sys.exit(main())
