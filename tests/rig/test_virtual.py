"""The virtual rig through the same Rig/Camera interfaces the clinic uses."""

import numpy as np


def test_open_virtual_rig_captures_a_stereo_pair():
    from bctscan.rig import RigProfile, open_rig

    rep = open_rig(RigProfile(), scale=0.25)
    assert rep.rig.missing() == []
    shot = rep.rig.capture()
    left, right = shot.left.decode(), shot.right.decode()
    assert left.shape == right.shape == (500, 752)
    # both shutters are released by one barrier; the stamp is the trigger, not the render
    assert shot.skew_s < 0.05
    assert not (left == right).all()


def test_virtual_camera_live_view_shows_the_torso_and_the_slide():
    """Live view is a low-resolution render of what the camera sees now (slide or room light)."""
    from bctscan.rig import RigProfile, open_rig, render_slide

    rig = open_rig(RigProfile(), scale=0.25).rig
    dark = rig.left.preview()
    assert dark.shape == (319, 480, 3) and dark.dtype == np.uint8
    grey = dark.mean(axis=2)
    centre, corner = grey[100:220, 180:300].mean(), grey[:40, :40].mean()
    assert centre > 3 * corner + 20, "the lit torso should stand out from the dark room"
    rig.projector.show(render_slide(rig.profile.pattern))
    lit = rig.left.preview().mean(axis=2)
    # stripes: strong column-to-column variation across the torso that room light lacks
    assert (
        np.abs(np.diff(lit[150, 180:300])).mean() > 2 * np.abs(np.diff(grey[150, 180:300])).mean()
    )
