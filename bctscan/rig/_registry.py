"""Rig kinds provided by packages above ``rig``: a kind name -> a function that opens it.

``rig`` knows cameras, projectors and profiles but nothing about the simulated world; the
virtual rig lives in :mod:`bctscan.sim`, which imports ``rig``. To let :func:`bctscan.rig.open_rig`
open a ``kind="virtual"`` profile without ``rig`` importing ``sim`` (an import cycle), ``sim``
registers its opener here when it is imported, and :func:`rig_opener` imports the providing
package by name the first time a kind is asked for.
"""

from __future__ import annotations

import importlib
import threading
from typing import TYPE_CHECKING, Protocol

from bctscan.errors import DeviceError

if TYPE_CHECKING:
    from bctscan.rig._devices import Projector
    from bctscan.rig._profile import RigProfile
    from bctscan.rig._rig import Rig


class RigOpener(Protocol):
    """Opens the devices of one rig kind (called as ``opener(profile, projector, ...)``)."""

    def __call__(
        self,
        profile: RigProfile,
        projector: Projector | None,
        *,
        scene: str,
        seed: int,
        scale: float,
    ) -> Rig:
        """Open the rig.

        Parameters
        ----------
        profile : RigProfile
            The profile asked for (a registered kind may ignore its camera entries).
        projector : Projector or None
            A slide display the rig should also drive (e.g. the app's full-screen window).
        scene : str
            Scene name or file, for simulated kinds.
        seed : int
            Random seed, for simulated kinds.
        scale : float
            Image size factor, for simulated kinds (1.0 is the profile's full size).

        Returns
        -------
        Rig
            The opened rig.
        """
        ...


#: Kind name -> the package that registers it when imported (looked up by name, never
#: imported by ``rig`` at module level).
PROVIDERS: dict[str, str] = {"virtual": "bctscan.sim"}

_OPENERS: dict[str, RigOpener] = {}
_LOCK = threading.Lock()


def register_rig_kind(kind: str, opener: RigOpener) -> None:
    """Make ``kind`` openable by :func:`bctscan.rig.open_rig`.

    Parameters
    ----------
    kind : str
        The ``RigProfile.kind`` value, e.g. ``"virtual"``.
    opener : RigOpener
        Called as ``opener(profile, projector, scene=..., seed=..., scale=...)``.

    Raises
    ------
    ValueError
        If ``kind`` is empty or a different opener is already registered for it.
    """
    if not kind:
        raise ValueError("a rig kind needs a non-empty name")
    with _LOCK:
        old = _OPENERS.get(kind)
        if old is not None and old is not opener:
            raise ValueError(f"rig kind {kind!r} is already registered by {old!r}")
        _OPENERS[kind] = opener


def rig_opener(kind: str) -> RigOpener | None:
    """The opener registered for ``kind``, importing its provider on first use.

    Parameters
    ----------
    kind : str

    Returns
    -------
    RigOpener or None
        None when no package provides ``kind`` (e.g. ``"gphoto2"``, which ``rig`` opens itself).

    Raises
    ------
    DeviceError
        If the package that provides ``kind`` cannot be imported; the message says which and why.
    """
    opener = _OPENERS.get(kind)
    if opener is not None or kind not in PROVIDERS:
        return opener
    module = PROVIDERS[kind]
    try:
        importlib.import_module(module)
    except ImportError as exc:
        raise DeviceError(
            f"the {kind} rig is not installed ({module}: {exc}); reinstall bctscan"
        ) from exc
    opener = _OPENERS.get(kind)
    if opener is None:
        raise DeviceError(f"{module} did not register the {kind} rig; reinstall bctscan")
    return opener


def registered_kinds() -> list[str]:
    """Kinds that can be opened without importing anything more, sorted.

    Returns
    -------
    list of str
    """
    return sorted(_OPENERS)
