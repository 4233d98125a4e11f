"""``bctscan assess --reference``: another scanner's mesh, in another frame and format."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bctscan.assess import compare_with_reference, vertex_normals
from bctscan.assess._compare import vertex_areas
from bctscan.cli import main
from bctscan.report import export_mesh
from bctscan.sim import named_scene
from tests.virtual_torso import camera_torso


@pytest.fixture(scope="module")
def torso():
    v, f, _, _ = camera_torso(named_scene("default"), n_around=200, n_rows=120)
    return v, f


def _front(v, f, keep_y=None):
    """The part a front scanner sees: faces facing the cameras (-z), optionally a height band."""
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    m = fn[:, 2] < 0
    if keep_y is not None:
        m &= (v[f].mean(axis=1)[:, 1] > keep_y[0]) & (v[f].mean(axis=1)[:, 1] < keep_y[1])
    used = np.unique(f[m])
    remap = np.full(len(v), -1)
    remap[used] = np.arange(len(used))
    return v[used], remap[f[m]]


def test_offset_scan_in_another_frame(torso, tmp_path, capsys):
    v, f = torso
    sv, sf = _front(v, f)
    noise = np.random.default_rng(1).normal(0.0, 0.2, len(sv))
    scan = sv + noise[:, None] * vertex_normals(sv, sf)  # 0.2 mm noise along the normals
    # the reference: the whole torso from another scanner, y up, 30 mm away and turned
    th = np.radians(5.0)
    R = np.array([[np.cos(th), 0, np.sin(th)], [0, 1, 0], [-np.sin(th), 0, np.cos(th)]])
    ref = (v * [1, -1, -1]) @ R.T + [30.0, -20.0, 10.0]
    mesh, other = tmp_path / "scan.ply", tmp_path / "other.stl"
    export_mesh(mesh, scan, sf)
    export_mesh(other, ref, f)
    rc = main(
        [
            "assess",
            str(mesh),
            "--reference",
            str(other),
            "--reference-y-up",
            "--json",
            "--plots",
            str(tmp_path / "p"),
        ]
    )
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["init"] == "landmarks"
    a = out["to_reference_mm"]
    assert a["mean"] == pytest.approx(0.16, abs=0.03) and abs(a["mean_signed"]) < 0.03
    assert out["overlap"] > 0.98
    # the registration is the true motion: every scan vertex lands where it belongs
    m = np.array(out["registration"]["matrix"])
    np.testing.assert_allclose(
        sv @ m[:3, :3].T + m[:3, 3], (sv * [1, -1, -1]) @ R.T + [30.0, -20.0, 10.0], atol=0.3
    )
    # the front scan covers about the front half of the closed reference
    assert 0.3 < out["coverage"] < 0.7
    for name in ("distance_map.png", "distance_histogram.png"):
        assert (tmp_path / "p" / name).read_bytes().startswith(b"\x89PNG")


def test_partial_scan_coverage(torso):
    v, f = torso
    full_v, full_f = _front(v, f)
    y = full_v[:, 1]
    part_v, part_f = _front(v, f, keep_y=(np.percentile(y, 25), np.percentile(y, 75)))
    res = compare_with_reference(part_v, part_f, full_v, full_f)
    assert res.to_reference.mean < 0.05 and res.overlap > 0.99
    want = vertex_areas(part_v, part_f).sum() / vertex_areas(full_v, full_f).sum()
    assert res.coverage == pytest.approx(want, abs=0.03)
    assert res.from_reference.p95 > 20  # the rest of the reference is far from the partial scan


def test_reference_errors(torso, tmp_path, capsys):
    v, f = torso
    export_mesh(tmp_path / "a.ply", v, f)
    assert main(["assess", str(tmp_path / "a.ply"), "--reference", str(tmp_path / "none.obj")]) != 0
    assert "does not exist" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["assess", str(tmp_path / "a.ply")])  # --truth or --reference is required
    assert "--truth" in capsys.readouterr().err
