"""``python -m wbc`` runs the command line."""

import sys

from wbc.app.cli import main

sys.exit(main())
