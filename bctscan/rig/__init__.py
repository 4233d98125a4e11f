"""Devices: camera/projector protocols, folder replay, the stereo rig, the slide."""

from bctscan.rig._rig import Rig, StereoShot
from bctscan.rig.capture_folder import CaptureFolder, write_capture
from bctscan.rig.devices import Camera, CameraStatus, Frame, Projector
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
    "Camera", "CameraSpec", "CameraStatus", "CaptureFolder", "FolderCamera", "Frame",
    "NullProjector", "Projector", "ProjectorSpec", "Rig", "RigGeometry", "RigProfile",
    "StereoShot", "StripePattern", "landmark_columns", "render_slide", "stripe_profile",
    "write_capture",
]
