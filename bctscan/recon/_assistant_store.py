"""Per patient, the skin-tone class and the exposure settings that gave a good test pair."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from bctscan.errors import InputError
from bctscan.recon._assistant_exposure import Exposure
from bctscan.recon._assistant_measure import CLASS_BOUNDS_EV

if TYPE_CHECKING:
    from bctscan.recon._assistant import AssistantResult


class SkinToneStore:
    """Per patient, the skin-tone class and the settings that gave a good test pair.

    A JSON file, by default beside the rig profile (``<profile>.exposure.json``)::

        {"schema_version": 1,
         "class_bounds_ev": [-1.0, -2.3],
         "patients": {"P-001": {"skin_class": "dark", "skin_ev": -3.1, "alpha": 1.0,
                                "exposures": {"left": {"shutter_s": 0.0333, "iso": 400}, ...},
                                "updated": "2026-12-20T14:02:11Z"}},
         "classes": {"dark": {... the last good settings of any patient of that class ...}}}

    Parameters
    ----------
    path : path
        The file; it need not exist yet.
    """

    SCHEMA_VERSION = 1

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        #: The file's content: ``schema_version``, ``class_bounds_ev``, ``patients``, ``classes``.
        self.data: dict[str, Any] = {
            "schema_version": self.SCHEMA_VERSION,
            "class_bounds_ev": list(CLASS_BOUNDS_EV),
            "patients": {},
            "classes": {},
        }
        if self.path.exists():
            try:
                loaded = json.loads(self.path.read_text())
            except (OSError, ValueError) as exc:
                raise InputError(
                    f"skin-tone store {self.path} is not readable JSON: {exc}"
                ) from exc
            if not isinstance(loaded, dict) or loaded.get("schema_version") != self.SCHEMA_VERSION:
                raise InputError(
                    f"skin-tone store {self.path} is not a schema {self.SCHEMA_VERSION} store"
                )
            self.data.update(loaded)

    @staticmethod
    def beside(profile_path: str | Path) -> SkinToneStore:
        """The store beside a rig profile file: ``rig.json`` -> ``rig.exposure.json``.

        Parameters
        ----------
        profile_path : str or Path
            The rig profile file.

        Returns
        -------
        SkinToneStore
        """
        p = Path(profile_path)
        return SkinToneStore(p.with_name(p.stem + ".exposure.json"))

    @property
    def class_bounds(self) -> tuple[float, float]:
        """The skin-class bounds in use (see :func:`skin_class`), stops.

        Returns
        -------
        tuple of two float
        """
        b = self.data.get("class_bounds_ev", CLASS_BOUNDS_EV)
        return float(b[0]), float(b[1])

    def remember(self, patient: str, result: AssistantResult) -> bool:
        """Keep a converged result's class and settings for ``patient`` (and its class).

        Parameters
        ----------
        patient : str
            Patient ID; ``""`` keeps the class's settings only.
        result : AssistantResult
            What the assistant did.

        Returns
        -------
        bool
            False (nothing kept) when the result did not converge or has no class.
        """
        if not result.converged or not result.skin_class:
            return False
        entry = {
            "skin_class": result.skin_class,
            "skin_ev": round(result.skin_ev, 3),
            "alpha": result.alpha,
            "exposures": {
                r: {"shutter_s": e.shutter_s, "iso": e.iso} for r, e in result.exposures.items()
            },
            "updated": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
        if patient:
            self.data["patients"][str(patient)] = entry
        self.data["classes"][result.skin_class] = {k: v for k, v in entry.items() if k != "skin_ev"}
        self.save()
        return True

    def patient_class(self, patient: str) -> str:
        """The remembered class of ``patient`` ("" if unknown).

        Parameters
        ----------
        patient : str
            Patient ID.

        Returns
        -------
        str
        """
        return str(self.data["patients"].get(str(patient), {}).get("skin_class", ""))

    def start(
        self, patient: str | None = None, skin_class: str | None = None
    ) -> tuple[dict[str, Exposure], float] | None:
        """Settings to begin the test shots with.

        The patient's own, else those last good for their (or the given) skin class.

        Parameters
        ----------
        patient : str, optional
            Patient ID.
        skin_class : str, optional
            Skin class to fall back on when the patient has no settings kept.

        Returns
        -------
        tuple of (dict of role -> Exposure, float) or None
            Per-camera exposures and the slide white level; None when nothing is known.
        """
        entry = self.data["patients"].get(str(patient)) if patient else None
        if entry is None:
            cls = skin_class or (self.patient_class(patient) if patient else "")
            entry = self.data["classes"].get(cls) if cls else None
        if entry is None:
            return None
        ex = {
            r: Exposure(float(v["shutter_s"]), float(v["iso"]))
            for r, v in entry["exposures"].items()
        }
        return ex, float(entry["alpha"])

    def save(self) -> None:
        """Write the store (through a temporary file beside it, replaced in one step)."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text(json.dumps(self.data, indent=2, sort_keys=True))
        tmp.replace(self.path)
