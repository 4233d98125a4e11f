import multiprocessing
import sys

if __name__ == "__main__":
    # a spawned helper process of the frozen app starts this executable again: let it serve
    multiprocessing.freeze_support()
    from bctscan.cli import main

    sys.exit(main())
