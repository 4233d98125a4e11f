"""bctscan.io: reading every format we promise, and clear errors for what we refuse."""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest

from bctscan.errors import InputError
from bctscan.io import atomic_write_bytes, encode_image, read_image, to_float01, write_image
from tests.fixtures_raw import write_dng


@pytest.fixture(scope="module")
def grad16():
    """A 16-bit grey ramp using the full range (values a uint8 could not hold)."""
    r = np.linspace(0, 65535, 64 * 48).reshape(48, 64)
    return r.astype(np.uint16)


@pytest.mark.parametrize("suffix", [".png", ".tif", ".tiff", ".TIF"])
def test_16bit_grey_reads_at_full_depth(tmp_path, grad16, suffix):
    p = tmp_path / f"g{suffix}"
    assert cv2.imwrite(str(p), grad16)
    img = read_image(p)
    assert img.dtype == np.uint16 and img.shape == (48, 64)
    np.testing.assert_array_equal(img, grad16)
    f = to_float01(img)
    assert f.dtype == np.float32 and f.max() == 1.0 and f.min() == 0.0


@pytest.mark.parametrize("suffix", [".png", ".tif"])
def test_16bit_colour_reads_as_colour_or_grey(tmp_path, grad16, suffix):
    bgr = np.dstack([grad16, grad16 // 2, 65535 - grad16])
    p = tmp_path / f"c{suffix}"
    assert cv2.imwrite(str(p), bgr)
    colour = read_image(p, grey=False)
    assert colour.dtype == np.uint16 and colour.shape == (48, 64, 3)
    np.testing.assert_array_equal(colour, bgr)
    grey = read_image(p)
    assert grey.dtype == np.uint16 and grey.shape == (48, 64)


def test_8bit_jpeg_colour_and_grey(tmp_path):
    img = np.zeros((40, 60, 3), np.uint8)
    img[:, :30] = (255, 0, 0)
    p = tmp_path / "c.JPG"
    write_image(p, img)
    c = read_image(p, grey=False)
    assert c.dtype == np.uint8 and c.shape == (40, 60, 3)
    assert abs(int(c[20, 10, 0]) - 255) < 8
    g = read_image(p)
    assert g.shape == (40, 60) and g.dtype == np.uint8


def test_write_image_round_trip_png_is_lossless(tmp_path, grad16):
    p = tmp_path / "sub" / "x.png"
    write_image(p, grad16)
    np.testing.assert_array_equal(read_image(p), grad16)
    assert [q.name for q in p.parent.iterdir()] == ["x.png"], "no temporary files left"


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match=r"image .*nope.jpg does not exist"):
        read_image(tmp_path / "nope.jpg")


def test_directory_is_not_an_image(tmp_path):
    d = tmp_path / "dir.png"
    d.mkdir()
    with pytest.raises(InputError, match="does not exist|not a file"):
        read_image(d)


def test_empty_file(tmp_path):
    p = tmp_path / "empty.png"
    p.write_bytes(b"")
    with pytest.raises(InputError, match=r"empty \(0 bytes\)"):
        read_image(p)


def test_unsupported_suffix(tmp_path):
    p = tmp_path / "x.bmp"
    cv2.imwrite(str(p), np.zeros((4, 4), np.uint8))
    with pytest.raises(InputError, match="use JPEG, PNG, TIFF or camera RAW"):
        read_image(p)


@pytest.mark.parametrize("keep", [1, 2, 100, 0.5])
def test_truncated_jpeg(tmp_path, keep):
    data = encode_image(np.random.default_rng(0).integers(0, 255, (64, 64), dtype=np.uint8), ".jpg")
    n = int(len(data) * keep) if isinstance(keep, float) else keep
    p = tmp_path / "t.jpg"
    p.write_bytes(data[:n])
    with pytest.raises(InputError, match="truncated"):
        read_image(p)


def test_jpeg_with_zero_padding_after_the_end_marker_reads(tmp_path):
    """Some cameras pad the file after the JPEG end marker; that is not truncation."""
    img = np.full((16, 16), 77, np.uint8)
    p = tmp_path / "padded.jpg"
    p.write_bytes(encode_image(img, ".jpg") + b"\x00" * 32)
    assert read_image(p).shape == (16, 16)


def test_truncated_png(tmp_path, grad16):
    data = encode_image(grad16, ".png")
    p = tmp_path / "t.png"
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="cannot be decoded|truncated"):
        read_image(p)


@pytest.mark.parametrize("suffix", [".jpg", ".png", ".tif"])
def test_not_an_image(tmp_path, suffix):
    p = tmp_path / f"notes{suffix}"
    p.write_bytes(
        b"this is a text file, not a picture\n" * 10 + (b"\xff\xd9" if suffix == ".jpg" else b"")
    )
    with pytest.raises(InputError, match="cannot be decoded"):
        read_image(p)


def test_atomic_write_leaves_old_file_on_failure(tmp_path, monkeypatch):
    p = tmp_path / "a.bin"
    atomic_write_bytes(p, b"old")

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        atomic_write_bytes(p, b"new")
    assert p.read_bytes() == b"old"
    assert [q.name for q in tmp_path.iterdir()] == ["a.bin"]


def test_encode_refuses_unknown_format():
    with pytest.raises(InputError, match="cannot encode"):
        encode_image(np.zeros((4, 4), np.uint8), ".nope")


def test_atomic_write_gives_ordinary_permissions(tmp_path):
    """Not the temporary file's owner-only 0600: a calibration must be readable by the team."""
    old = os.umask(0o022)
    try:
        atomic_write_bytes(tmp_path / "c.json", b"{}")
    finally:
        os.umask(old)
    assert (tmp_path / "c.json").stat().st_mode & 0o777 == 0o644


# -- EXIF orientation: the pixel grid as stored -------------------------------------------
def _exif_jpeg(path, orientation, fmt="JPEG"):
    from PIL import Image

    a = np.zeros((40, 60, 3), np.uint8)
    a[:10, :20] = 255  # a white block at the top left of the stored grid
    im = Image.fromarray(a)
    exif = Image.Exif()
    exif[0x0112] = orientation
    im.save(path, fmt, exif=exif.tobytes(), **({"quality": 95} if fmt == "JPEG" else {}))


@pytest.mark.parametrize("suffix, fmt", [(".jpg", "JPEG"), (".png", "PNG")])
def test_exif_orientation_is_ignored_with_a_warning(tmp_path, caplog, suffix, fmt):
    p = tmp_path / f"turned{suffix}"
    _exif_jpeg(p, 6, fmt)
    with caplog.at_level("WARNING", logger="bctscan.io"):
        grey = read_image(p)
        colour = read_image(p, grey=False)
    assert grey.shape == (40, 60) and colour.shape == (40, 60, 3)  # not turned to 60x40
    assert grey[:10, :20].mean() > 240 and grey[20:, 30:].mean() < 15
    msgs = [r.getMessage() for r in caplog.records if r.name == "bctscan.io"]
    assert msgs and all("rotated 90 degrees clockwise (EXIF orientation 6)" in m for m in msgs)
    assert "read as stored" in msgs[0] and p.name in msgs[0]


def test_upright_exif_gives_no_warning(tmp_path, caplog):
    p = tmp_path / "upright.jpg"
    _exif_jpeg(p, 1)
    with caplog.at_level("WARNING", logger="bctscan.io"):
        assert read_image(p).shape == (40, 60)
    assert not [r for r in caplog.records if r.name == "bctscan.io"]


# -- 12-bit data in 16-bit files ----------------------------------------------------------
@pytest.mark.parametrize("suffix", [".png", ".tif"])
def test_12bit_data_in_16bit_file_is_scaled_as_12bit(tmp_path, suffix):
    from bctscan.io import full_scale
    from bctscan.recon import _exposure

    ramp = np.linspace(0, 4095, 64 * 48).round().astype(np.uint16).reshape(48, 64)
    p = tmp_path / f"d12{suffix}"
    assert cv2.imwrite(str(p), ramp)
    img = read_image(p)
    assert img.dtype == np.uint16 and full_scale(img) == 4095.0
    f = to_float01(img)
    assert f.max() == 1.0 and abs(float(f[24, 32]) - ramp[24, 32] / 4095.0) < 1e-6
    assert full_scale(np.array([4096], np.uint16)) == 65535.0
    assert _exposure.full_scale is full_scale  # one definition for reading and reconstruction


# -- camera RAW ---------------------------------------------------------------------------
def test_raw_without_rawpy_is_refused_in_one_line(tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "rawpy", None)  # as if bctscan[raw] were not installed
    p = tmp_path / "IMG_0001.NEF"
    p.write_bytes(b"\0" * 64)
    with pytest.raises(InputError) as e:
        read_image(p)
    assert str(e.value) == "RAW file IMG_0001.NEF: install bctscan[raw] or set the cameras to JPEG"


def test_calibrate_cli_refuses_raw_without_rawpy(tmp_path, monkeypatch, capsys):
    import sys

    from bctscan.cli import main

    monkeypatch.setitem(sys.modules, "rawpy", None)
    for side in ("L", "R"):
        (tmp_path / f"{side}1.cr2").write_bytes(b"\0" * 64)
    rc = main(
        [
            "calibrate",
            "--left",
            str(tmp_path / "L*.cr2"),
            "--right",
            str(tmp_path / "R*.cr2"),
            "--board",
            "9x6",
            "--square",
            "25",
            "-o",
            str(tmp_path / "c.json"),
        ]
    )
    err = capsys.readouterr().err
    assert rc != 0 and err.count("\n") == 1
    assert "RAW file L1.cr2: install bctscan[raw] or set the cameras to JPEG" in err


def test_dng_reads_in_linear_light(tmp_path):
    pytest.importorskip("rawpy")
    ramp = np.tile(np.linspace(200, 3800, 96), (64, 1)).astype(np.uint16)  # linear sensor ramp
    p = tmp_path / "frame.dng"
    write_dng(p, ramp)
    img = read_image(p)
    colour = read_image(p, grey=False)
    assert img.dtype == np.uint16 and img.shape == (64, 96) and colour.shape == (64, 96, 3)
    row = img[32, 8:-8].astype(float)
    x = np.arange(len(row))
    fit = np.polyval(np.polyfit(x, row, 1), x)
    # linear in, linear out: a straight line (a 2.2 gamma would bow it by ~20% of the range)
    assert np.max(np.abs(row - fit)) < 0.01 * (row.max() - row.min())
    assert 0.8 < (row[-1] / row[0]) / (ramp[32, -9] / ramp[32, 8]) < 1.25


def test_damaged_dng_is_one_line(tmp_path):
    pytest.importorskip("rawpy")
    p = tmp_path / "bad.dng"
    p.write_bytes(b"II*\0garbage" * 10)
    with pytest.raises(InputError, match=r"RAW file .*bad.dng cannot be decoded"):
        read_image(p)
