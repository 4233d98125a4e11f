"""Devices: camera/projector protocols, folder replay, the stereo rig, the slide."""

from bctscan.rig._rig import Rig, StereoShot
from bctscan.rig.capture_folder import CaptureFolder, write_capture
from bctscan.rig.devices import Camera, CameraStatus, Frame, Projector
from bctscan.rig.discover import RigReport, open_rig
from bctscan.rig.pattern import landmark_columns, render_slide, stripe_profile
from bctscan.rig.profile import (
    CameraSpec,
    ProjectorSpec,
    RigGeometry,
    RigProfile,
    StripePattern,
)
from bctscan.rig.replay import FolderCamera, NullProjector

__all__ = [
    "Camera",
    "CameraSpec",
    "CameraStatus",
    "CaptureFolder",
    "FolderCamera",
    "Frame",
    "NullProjector",
    "Projector",
    "ProjectorSpec",
    "Rig",
    "RigGeometry",
    "RigProfile",
    "RigReport",
    "StereoShot",
    "StripePattern",
    "landmark_columns",
    "open_rig",
    "render_slide",
    "stripe_profile",
    "write_capture",
]
