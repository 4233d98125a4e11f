"""Devices: camera/projector protocols, folder replay, the stereo rig, the slide."""

from bctscan.rig._capture_folder import CaptureFolder, write_capture
from bctscan.rig._devices import Camera, CameraStatus, Frame, Projector
from bctscan.rig._discover import RigReport, open_rig
from bctscan.rig._gphoto import GPhoto2Camera, list_cameras
from bctscan.rig._pattern import landmark_columns, render_slide, stripe_profile
from bctscan.rig._profile import (
    CameraSettings,
    CameraSpec,
    ProjectorSpec,
    RigGeometry,
    RigProfile,
    StripePattern,
    TriggerSpec,
    default_profile_path,
    parse_shutter,
)
from bctscan.rig._replay import FolderCamera, NullProjector
from bctscan.rig._rig import Rig, StereoShot

__all__ = [
    "Camera",
    "CameraSettings",
    "CameraSpec",
    "CameraStatus",
    "CaptureFolder",
    "FolderCamera",
    "Frame",
    "GPhoto2Camera",
    "NullProjector",
    "Projector",
    "ProjectorSpec",
    "Rig",
    "RigGeometry",
    "RigProfile",
    "RigReport",
    "StereoShot",
    "StripePattern",
    "TriggerSpec",
    "default_profile_path",
    "landmark_columns",
    "list_cameras",
    "open_rig",
    "parse_shutter",
    "render_slide",
    "stripe_profile",
    "write_capture",
]
