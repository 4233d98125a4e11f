"""Tolerances and constants shared across the library (one place, like trimesh's).

Units: millimetres for 3D, pixels for images, seconds for time.
"""

# Schema versions: each file format has its own, raised when one of its fields changes meaning
# or goes; a reader reads older versions and refuses a newer one
# (:func:`bctscan._models.check_schema_version`). The pipeline's formats keep theirs beside
# their reader and writer (``CALIBRATION_SCHEMA_VERSION`` in ``bctscan.calib._format``,
# ``PARAMS_SCHEMA_VERSION`` in ``bctscan.recon._params``, ``RESULT_SCHEMA_VERSION`` in
# ``bctscan.batch._jobs``, ``SUMMARY_SCHEMA_VERSION`` in ``bctscan.validate``); the devices'
# and the simulator's are here.

#: ``capture.json`` and an incomplete capture's note (``bctscan.rig`` capture folders).
CAPTURE_SCHEMA_VERSION = 1

#: A rig profile (``RigProfile``: ``rig.json``, ``bctscan rig assign``).
RIG_PROFILE_SCHEMA_VERSION = 1

#: A virtual-rig scene (``SceneConfig``: ``bctscan sim --config``).
SCENE_SCHEMA_VERSION = 1

#: Default DSLR frame (the paper's Nikon D70s), width x height in pixels.
DSLR_SIZE = (3008, 2000)

#: Pixel pitch of the D70s sensor (23.7 mm / 3008 px), micrometres.
DSLR_PIXEL_PITCH_UM = 7.88

#: Nominal camera-to-torso distance, mm (the paper's rig).
STANDOFF_MM = 1300.0

#: A reconstructed vertex further than this from the true surface is a gross error, mm.
GROSS_ERROR_MM = 5.0

#: Coverage counts a true-surface sample as covered if a vertex lies within this, mm.
COVERAGE_RADIUS_MM = 3.0

#: Contour comparison: a true silhouette point farther than this from the scan, where the
#: scan's own silhouette lies on the true surface, is a hole in the scan, not an error, mm.
CONTOUR_GAP_MM = 1.0

#: Two shots whose trigger times differ by more than this are not a stereo pair, s.
MAX_TRIGGER_SKEW_S = 0.050

#: Fraction of pixels at 255 above which an image is called over-exposed.
MAX_SATURATED_FRACTION = 0.05
