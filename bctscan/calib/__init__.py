"""Chessboard and ChArUco stereo calibration, its file format and quality checks.

- :func:`calibrate_stereo` — files in, :class:`StereoCalibration` out (``bctscan calibrate``).
- :func:`calibrate_charuco` — the same for a ChArUco board (:func:`parse_charuco`), partial
  views included.
- :func:`write_opencv_yaml` — a calibration as OpenCV ``FileStorage`` YAML.
- :class:`CalibrationSession` — the same, one pair at a time, for the GUI wizard.
- :func:`find_board` — the corner finder both use.
"""

from bctscan.calib._charuco import CharucoSpec, calibrate_charuco, find_charuco, parse_charuco
from bctscan.calib._corners import BoardView, board_object_points, find_board
from bctscan.calib._format import StereoCalibration
from bctscan.calib._opencv_export import read_opencv_yaml, write_opencv_yaml
from bctscan.calib._session import CalibrationSession, PairResult
from bctscan.calib._solve import (
    DEFAULT_ALPHA,
    DEFAULT_MAX_RMS_PX,
    DEFAULT_MIN_VIEWS,
    MODELS,
    solve_stereo,
)
from bctscan.calib._stereo import calibrate_stereo, pair_paths

__all__ = [
    "BoardView",
    "CalibrationSession",
    "CharucoSpec",
    "DEFAULT_ALPHA",
    "DEFAULT_MAX_RMS_PX",
    "DEFAULT_MIN_VIEWS",
    "MODELS",
    "PairResult",
    "StereoCalibration",
    "board_object_points",
    "calibrate_charuco",
    "calibrate_stereo",
    "find_board",
    "find_charuco",
    "pair_paths",
    "parse_charuco",
    "read_opencv_yaml",
    "solve_stereo",
    "write_opencv_yaml",
]
