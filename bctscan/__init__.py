"""bctscan: stereo structured-light torso scanner for cosmetic follow-up after BCT.

The library is Qt-free: everything here imports and runs with no display and no camera.

The notebook-sized API (each name is loaded on first use, so ``import bctscan`` stays light)::

    from bctscan import reconstruct, calibrate, assess, Study

- :func:`reconstruct` -- a stereo pair (files, images or a capture folder) to a mesh;
- :func:`calibrate` -- chessboard or ChArUco photographs to a stereo calibration;
- :mod:`assess <bctscan.assess>` -- landmarks, volumes, asymmetry, accuracy, follow-up;
- :class:`Study <bctscan.store.Study>` -- the study store (patients, visits, captures, results).
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING, Any

try:
    __version__ = version("bctscan")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+source"

if TYPE_CHECKING:
    from bctscan import assess
    from bctscan._api import calibrate, reconstruct
    from bctscan.store import Study

#: name -> (module, attribute or None for the module itself), imported on first access
_LAZY: dict[str, tuple[str, str | None]] = {
    "reconstruct": ("bctscan._api", "reconstruct"),
    "calibrate": ("bctscan._api", "calibrate"),
    "assess": ("bctscan.assess", None),
    "Study": ("bctscan.store", "Study"),
}

__all__ = ["Study", "__version__", "assess", "calibrate", "reconstruct"]


def __getattr__(name: str) -> Any:
    """Import a public name of the notebook API the first time it is asked for.

    Parameters
    ----------
    name : str
        The attribute asked for.

    Returns
    -------
    object
        The function, class or module (also kept in this module's namespace).

    Raises
    ------
    AttributeError
        ``name`` is not part of bctscan's top level.
    """
    try:
        module_name, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'bctscan' has no attribute {name!r}") from None
    module = importlib.import_module(module_name)
    value = module if attr is None else getattr(module, attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The module's names, the lazily loaded ones included.

    Returns
    -------
    list of str
        Sorted names.
    """
    return sorted(set(globals()) | set(_LAZY))
