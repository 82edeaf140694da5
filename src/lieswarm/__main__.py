"""``python -m lieswarm`` runs the command line."""

import sys

from lieswarm.cli import main

sys.exit(main())
