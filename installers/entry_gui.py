import sys

from bctscan_ui.app import main

sys.exit(main())
