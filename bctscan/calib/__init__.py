"""Chessboard stereo calibration, its file format and quality checks."""

from bctscan.calib._format import StereoCalibration

__all__ = ["StereoCalibration"]
