"""``RunContext``: what every stage of one reconstruction may read besides earlier records.

Its own module so that the stage modules (:mod:`bctscan.recon._image_stages`,
:mod:`bctscan.recon._pair_stages`) and the runner that sequences them
(:mod:`bctscan.recon._pipeline`) all import it without importing one another in a circle.
"""

from __future__ import annotations

from dataclasses import dataclass

from bctscan.calib._format import StereoCalibration
from bctscan.recon._params import ReconstructionParams
from bctscan.recon._rectify import Rectification


@dataclass
class RunContext:
    """What every stage may read: the parameters, the rig's rectification, run options.

    ``warnings`` collects the operator's plain-language notes as the checks find them.

    Attributes
    ----------
    p : ReconstructionParams
        The run's parameters.
    rect : Rectification
        The rectification of the run's calibration.
    calibration : StereoCalibration
        The stereo calibration the pair is reconstructed with.
    debug : bool
        Keep every record and the stage images (``reconstruct(debug=True)``).
    fft_workers : int
        Threads each image's FFTs may use.
    warnings : list of str
        Notes for the operator, appended by the checks.
    """

    p: ReconstructionParams
    rect: Rectification
    calibration: StereoCalibration
    debug: bool
    fft_workers: int
    warnings: list[str]
