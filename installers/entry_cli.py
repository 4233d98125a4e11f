import sys

from bctscan.cli import main

sys.exit(main())
