"""Meshes from other tools in metres or inches: refused with the unit to pass, then read in mm
(a real torso mesh from the virtual rig, written by trimesh; no render)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bctscan.cli import main


@pytest.fixture(scope="module")
def torso_in_metres(tmp_path_factory):
    import trimesh

    from bctscan.sim import named_scene
    from tests.virtual_torso import camera_torso

    v, f, _, _ = camera_torso(named_scene("default"), n_around=220, n_rows=130)
    d = tmp_path_factory.mktemp("units")
    trimesh.Trimesh(v, f, process=False).export(d / "torso_mm.ply")
    trimesh.Trimesh(v / 1000.0, f, process=False).export(d / "torso_m.ply")
    trimesh.Trimesh(v / 25.4, f, process=False).export(d / "torso_in.stl")
    return d


def test_a_mesh_in_metres_is_refused_with_the_unit_to_pass(torso_in_metres, capsys):
    rc = main(["measure", str(torso_in_metres / "torso_m.ply")])
    err = capsys.readouterr().err
    assert rc == 3 and "looks like metres, so pass --unit m" in err and "Traceback" not in err
    rc = main(["export", str(torso_in_metres / "torso_in.stl"), "-o", "x.obj"])
    assert rc == 3 and "looks like inches, so pass --unit in" in capsys.readouterr().err
    mm, m = str(torso_in_metres / "torso_mm.ply"), str(torso_in_metres / "torso_m.ply")
    rc = main(["assess", mm, "--reference", m])
    assert rc == 3 and "so pass --reference-unit m" in capsys.readouterr().err


def test_the_unit_given_reads_it_in_mm(torso_in_metres, capsys):
    assert main(["measure", str(torso_in_metres / "torso_mm.ply"), "--json"]) == 0
    in_mm = json.loads(capsys.readouterr().out)
    assert main(["measure", str(torso_in_metres / "torso_m.ply"), "--unit", "m", "--json"]) == 0
    in_m = json.loads(capsys.readouterr().out)
    for s in ("left", "right"):
        assert in_m["volume_ml"][s] == pytest.approx(in_mm["volume_ml"][s], rel=1e-4)
    out = torso_in_metres / "converted.ply"
    assert (
        main(["export", str(torso_in_metres / "torso_in.stl"), "--unit", "in", "-o", str(out)]) == 0
    )
    import trimesh

    got = trimesh.load(out, process=False)
    ref = trimesh.load(torso_in_metres / "torso_mm.ply", process=False)
    assert np.abs(np.ptp(got.vertices, axis=0) - np.ptp(ref.vertices, axis=0)).max() < 0.01
