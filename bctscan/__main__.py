"""``python -m bctscan``: the command line (:func:`bctscan.cli.main`)."""

import sys

from bctscan.cli import main

sys.exit(main())
