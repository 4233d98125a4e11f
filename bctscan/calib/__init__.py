"""Chessboard stereo calibration, its file format and quality checks.

- :func:`calibrate_stereo` — files in, :class:`StereoCalibration` out (``bctscan calibrate``).
- :class:`CalibrationSession` — the same, one pair at a time, for the GUI wizard.
- :func:`find_board` — the corner finder both use.
"""

from bctscan.calib._corners import BoardView, board_object_points, find_board
from bctscan.calib._format import StereoCalibration
from bctscan.calib._session import CalibrationSession, PairResult
from bctscan.calib._stereo import (
    DEFAULT_ALPHA,
    DEFAULT_MAX_RMS_PX,
    DEFAULT_MIN_VIEWS,
    MODELS,
    calibrate_stereo,
    pair_paths,
    solve_stereo,
)

__all__ = [
    "BoardView", "CalibrationSession", "DEFAULT_ALPHA", "DEFAULT_MAX_RMS_PX",
    "DEFAULT_MIN_VIEWS", "MODELS", "PairResult", "StereoCalibration", "board_object_points",
    "calibrate_stereo", "find_board", "pair_paths", "solve_stereo",
]
