"""`python -m graspdemo` runs the command line."""

import sys

from graspdemo.cli import main

sys.exit(main())
