import multiprocessing
import sys

if __name__ == "__main__":
    # the app runs the pipeline in a spawned child, which starts this executable again:
    # freeze_support() makes that child serve the pipeline instead of opening a second window
    multiprocessing.freeze_support()
    from bctscan_ui.app import main

    sys.exit(main())
