"""bctscan: stereo structured-light torso scanner for cosmetic follow-up after BCT.

The library is Qt-free: everything here imports and runs with no display and no camera.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("bctscan")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+source"

__all__ = ["__version__"]
