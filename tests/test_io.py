"""bctscan.io: reading every format we promise, and clear errors for what we refuse."""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest

from bctscan.errors import InputError
from bctscan.io import atomic_write_bytes, encode_image, read_image, to_float01, write_image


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
    with pytest.raises(InputError, match="use JPEG, PNG or TIFF"):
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
    p.write_bytes(b"this is a text file, not a picture\n" * 10 + (b"\xff\xd9" if suffix == ".jpg" else b""))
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
