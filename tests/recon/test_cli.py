"""``bctscan reconstruct``: output, --json, --debug, and one clear line + exit 2 on bad input."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from bctscan.cli import main


@pytest.fixture(scope="module")
def pair(tmp_path_factory, synth_plane):
    d = tmp_path_factory.mktemp("pair")
    cv2.imwrite(str(d / "left.png"), synth_plane.left)
    cv2.imwrite(str(d / "right.png"), synth_plane.right)
    cv2.imwrite(str(d / "left.jpg"), synth_plane.left, [cv2.IMWRITE_JPEG_QUALITY, 97])
    cv2.imwrite(str(d / "right.jpg"), synth_plane.right, [cv2.IMWRITE_JPEG_QUALITY, 97])
    cv2.imwrite(str(d / "left16.tif"), synth_plane.left.astype(np.uint16) * 257)
    cv2.imwrite(str(d / "right16.tif"), synth_plane.right.astype(np.uint16) * 257)
    cv2.imwrite(str(d / "leftc.png"), cv2.cvtColor(synth_plane.left, cv2.COLOR_GRAY2BGR))
    synth_plane.calib.save(d / "calib.json")
    return d


def _run(capsys, *argv):
    rc = main(["reconstruct", *map(str, argv)])
    out, err = capsys.readouterr()
    return rc, out, err


def test_writes_ply_and_json(pair, tmp_path, capsys):
    out = tmp_path / "s.ply"
    rc, so, se = _run(
        capsys,
        pair / "left.jpg",
        pair / "right.jpg",
        "--calibration",
        pair / "calib.json",
        "-o",
        out,
        "--json",
    )
    assert rc == 0, se
    doc = json.loads(so)
    assert doc["points"] > 1000 and doc["triangles"] > 1000 and doc["seconds"] > 0
    assert "bias" in doc["timings"] and "mesh" in doc["timings"]
    assert out.read_bytes().startswith(b"ply\nformat binary_little_endian")


@pytest.mark.parametrize("left,right", [("left16.tif", "right16.tif"), ("leftc.png", "right.png")])
def test_16_bit_and_colour(pair, tmp_path, capsys, left, right):
    out = tmp_path / "s.ply"
    rc, _, se = _run(capsys, pair / left, pair / right, "-c", pair / "calib.json", "-o", out)
    assert rc == 0, se
    assert out.is_file()


def test_debug_images(pair, tmp_path, capsys):
    dbg = tmp_path / "dbg"
    rc, _, se = _run(
        capsys,
        pair / "left.png",
        pair / "right.png",
        "-c",
        pair / "calib.json",
        "-o",
        tmp_path / "s.ply",
        "--debug",
        dbg,
    )
    assert rc == 0, se
    names = {p.stem for p in dbg.glob("*.png")}
    for k in (
        "1_bias_left",
        "2_highpass_right",
        "3_gabor_left",
        "3_mask_right",
        "5_rectified_pair_labelled",
        "7_depth_map",
    ):
        assert k in names


def test_params_file(pair, tmp_path, capsys):
    pf = tmp_path / "p.yaml"
    pf.write_text("mesh_row_step: 4\n")
    rc, so, se = _run(
        capsys,
        pair / "left.png",
        pair / "right.png",
        "-c",
        pair / "calib.json",
        "-o",
        tmp_path / "s.ply",
        "--params",
        pf,
        "--json",
    )
    assert rc == 0, se
    bad = tmp_path / "bad.yaml"
    bad.write_text("mesh_row_step: lots\n")
    rc, _, se = _run(
        capsys,
        pair / "left.png",
        pair / "right.png",
        "-c",
        pair / "calib.json",
        "-o",
        tmp_path / "t.ply",
        "--params",
        bad,
    )
    assert rc == 3 and "mesh_row_step" in se and not (tmp_path / "t.ply").exists()


def _fails(capsys, tmp_path, argv, match):
    out = tmp_path / "out.ply"
    rc, so, se = _run(capsys, *argv, "-o", out)
    assert rc == 3
    lines = [ln for ln in se.strip().splitlines() if ln]
    assert len(lines) == 1, se
    assert match in lines[0], lines[0]
    assert not out.exists()
    assert not list(tmp_path.glob("*.partial"))
    return lines[0]


def test_truncated_image(pair, tmp_path, capsys):
    data = (pair / "left.jpg").read_bytes()
    bad = tmp_path / "trunc.jpg"
    bad.write_bytes(data[: len(data) // 2])
    _fails(capsys, tmp_path, [bad, pair / "right.jpg", "-c", pair / "calib.json"], "truncated")


def test_unreadable_image(pair, tmp_path, capsys):
    bad = tmp_path / "junk.png"
    bad.write_bytes(b"this is not a png at all")
    _fails(capsys, tmp_path, [bad, pair / "right.png", "-c", pair / "calib.json"], "junk.png")


def test_missing_image(pair, tmp_path, capsys):
    _fails(
        capsys,
        tmp_path,
        [tmp_path / "nope.png", pair / "right.png", "-c", pair / "calib.json"],
        "does not exist",
    )


def test_sizes_differ(pair, tmp_path, capsys, synth_plane):
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), synth_plane.right[:-10])
    _fails(
        capsys, tmp_path, [pair / "left.png", small, "-c", pair / "calib.json"], "differ in size"
    )


def test_calibration_for_other_size(pair, tmp_path, capsys, synth_plane):
    l2, r2 = tmp_path / "l2.png", tmp_path / "r2.png"
    cv2.imwrite(str(l2), cv2.resize(synth_plane.left, None, fx=0.5, fy=0.5))
    cv2.imwrite(str(r2), cv2.resize(synth_plane.right, None, fx=0.5, fy=0.5))
    _fails(capsys, tmp_path, [l2, r2, "-c", pair / "calib.json"], "calibration is for")


def test_not_a_calibration(pair, tmp_path, capsys):
    notcal = tmp_path / "notcal.json"
    notcal.write_text(json.dumps({"hello": 1}))
    _fails(
        capsys,
        tmp_path,
        [pair / "left.png", pair / "right.png", "-c", notcal],
        "not a bctscan stereo calibration",
    )
    garbage = tmp_path / "garbage.json"
    garbage.write_text("{{{{ not json")
    _fails(capsys, tmp_path, [pair / "left.png", pair / "right.png", "-c", garbage], "not JSON")


def test_no_stripes(pair, tmp_path, capsys, synth_plane):
    rng = np.random.default_rng(0)
    flat = tmp_path / "flat.png"
    cv2.imwrite(
        str(flat), (60 + rng.normal(0, 2, synth_plane.left.shape)).clip(0, 255).astype(np.uint8)
    )
    _fails(capsys, tmp_path, [flat, flat, "-c", pair / "calib.json"], "no stripes")


def test_landmark_not_found(pair, tmp_path, capsys, synth_plane):
    # paint the landmark's black over with stripes: take a stripe-only patch from elsewhere
    from bctscan.io import read_image

    img = read_image(pair / "right.png").copy()
    cols = np.arange(img.shape[1])
    prof = img[:, :].astype(np.float32)
    # find the landmark column band (darkest 25-px wide vertical band near the middle)
    band = np.convolve(prof.mean(0), np.ones(25) / 25, mode="same")
    mid = slice(img.shape[1] // 4, 3 * img.shape[1] // 4)
    c = int(np.argmin(band[mid])) + img.shape[1] // 4
    img[:, c - 40 : c + 40] = img[:, c - 40 - 120 : c + 40 - 120]
    nolm = tmp_path / "nolm.png"
    cv2.imwrite(str(nolm), img)
    _fails(capsys, tmp_path, [pair / "left.png", nolm, "-c", pair / "calib.json"], "landmark")
    assert cols.size  # keep linters quiet


def test_swapped(pair, tmp_path, capsys):
    _fails(
        capsys,
        tmp_path,
        [pair / "right.png", pair / "left.png", "-c", pair / "calib.json"],
        "left and right look swapped",
    )


def test_over_exposed(pair, tmp_path, capsys, synth_plane):
    hot = tmp_path / "hot.png"
    cv2.imwrite(str(hot), np.clip(synth_plane.left.astype(np.int32) * 4, 0, 255).astype(np.uint8))
    _fails(capsys, tmp_path, [hot, pair / "right.png", "-c", pair / "calib.json"], "over-exposed")


def test_output_must_be_ply(pair, tmp_path, capsys):
    rc = main(
        [
            "reconstruct",
            str(pair / "left.png"),
            str(pair / "right.png"),
            "-c",
            str(pair / "calib.json"),
            "-o",
            str(tmp_path / "x.obj"),
        ]
    )
    assert rc == 3
    assert ".ply" in capsys.readouterr().err
    assert Path(tmp_path / "x.obj").exists() is False
