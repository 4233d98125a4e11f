"""Validation and cosmetic metrics.

Accuracy against ground truth, the paper's side-view contour error (Fig. 10),
mesh-to-mesh distances for visit-to-visit change and scanner comparison, rigid ICP,
breast volume and left/right asymmetry. All distances are point-to-triangle and exact
(:class:`MeshQuery`), in mm.

Examples
--------
>>> from bctscan.assess import surface_accuracy, LIGHT_SKIN_TARGETS   # doctest: +SKIP
>>> rep = surface_accuracy(recon.vertices, bctscan.sim.load_truth(capture_dir))
>>> print(rep.format()); rep.meets(LIGHT_SKIN_TARGETS)
"""

from bctscan.assess._accuracy import (
    HARD_SCENE_TARGETS,
    LIGHT_SKIN_TARGETS,
    AccuracyReport,
    AccuracyTargets,
    coverage_samples,
    surface_accuracy,
)
from bctscan.assess._asymmetry import AsymmetryResult, asymmetry, mirror
from bctscan.assess._breast_volume import BreastRegion, breast_region
from bctscan.assess._closest import ClosestPoints, MeshQuery, closest_on_triangles, closest_points
from bctscan.assess._compare import (
    MeshDistance,
    Plane,
    VolumeResult,
    boundary_vertices,
    fit_plane,
    mesh_distance,
    vertex_normals,
    volume,
)
from bctscan.assess._contour import (
    ContourError,
    Profile,
    SideCamera,
    contour_error,
    image_profile,
    mesh_profile,
    roi_height_range,
    segment_side_image,
)
from bctscan.assess._coverage import VertexSnap, breast_coverage, height_coverage
from bctscan.assess._followup import (
    DISTANCE_REPEATABILITY_MM,
    VOLUME_REPEATABILITY_PERCENT,
    FollowupResult,
    SideChange,
    followup,
    stable_mask,
)
from bctscan.assess._landmark_set import (
    CAMERA_FRAME,
    LANDMARK_NAMES,
    Y_UP_FRAME,
    Landmarks,
    load_landmarks,
    not_seen_phrase,
    read_landmark_file,
)
from bctscan.assess._landmarks import detect_landmarks, landmarks_for
from bctscan.assess._measures import (
    Measures,
    bra,
    landmark_distances,
    measure_torso,
)
from bctscan.assess._reference import ReferenceComparison, compare_with_reference
from bctscan.assess._register import IcpResult, align_icp, surface_change
from bctscan.assess._surface_check import SurfaceCheck, check_surface
from bctscan.assess._validation import capture_contours

__all__ = [
    "AccuracyReport",
    "AccuracyTargets",
    "capture_contours",
    "AsymmetryResult",
    "ClosestPoints",
    "ContourError",
    "HARD_SCENE_TARGETS",
    "IcpResult",
    "LIGHT_SKIN_TARGETS",
    "MeshDistance",
    "MeshQuery",
    "Plane",
    "Profile",
    "SideCamera",
    "VolumeResult",
    "align_icp",
    "asymmetry",
    "boundary_vertices",
    "closest_on_triangles",
    "closest_points",
    "contour_error",
    "coverage_samples",
    "fit_plane",
    "image_profile",
    "mesh_distance",
    "mesh_profile",
    "mirror",
    "not_seen_phrase",
    "roi_height_range",
    "segment_side_image",
    "surface_accuracy",
    "surface_change",
    "vertex_normals",
    "volume",
    "CAMERA_FRAME",
    "LANDMARK_NAMES",
    "Y_UP_FRAME",
    "Landmarks",
    "detect_landmarks",
    "landmarks_for",
    "load_landmarks",
    "read_landmark_file",
    "BreastRegion",
    "Measures",
    "bra",
    "breast_region",
    "landmark_distances",
    "measure_torso",
    "DISTANCE_REPEATABILITY_MM",
    "VOLUME_REPEATABILITY_PERCENT",
    "FollowupResult",
    "SideChange",
    "followup",
    "stable_mask",
    "ReferenceComparison",
    "compare_with_reference",
    "SurfaceCheck",
    "check_surface",
    "VertexSnap",
    "breast_coverage",
    "height_coverage",
]
