"""FolderCamera (folder replay) and NullProjector."""

from __future__ import annotations

import numpy as np
import pytest

from bctscan.errors import DeviceError, InputError
from bctscan.io import encode_image
from bctscan.rig import Camera, FolderCamera, NullProjector, Projector


@pytest.fixture
def folder(tmp_path):
    for i in (3, 1, 2):
        img = np.full((8, 8), i * 40, np.uint8)
        (tmp_path / f"left{i:02d}.png").write_bytes(encode_image(img, ".png"))
        (tmp_path / f"right{i:02d}.jpg").write_bytes(encode_image(img, ".jpg"))
    (tmp_path / "notes.txt").write_text("not an image")
    return tmp_path


def test_replays_in_name_order_then_is_exhausted(folder):
    cam = FolderCamera(folder, "left*", name="L")
    assert isinstance(cam, Camera)
    assert cam.status().message == "3 of 3 images left"
    frames = [cam.capture() for _ in range(3)]
    assert [f.extra["source"].rsplit("/", 1)[-1] for f in frames] == [
        "left01.png",
        "left02.png",
        "left03.png",
    ]
    assert [int(f.decode()[0, 0]) for f in frames] == [40, 80, 120]
    assert frames[0].data == (folder / "left01.png").read_bytes(), "bytes exactly as on disk"
    assert frames[0].suffix == ".png" and frames[0].serial == "replay:L"
    assert frames[0].timestamp <= frames[1].timestamp <= frames[2].timestamp
    assert cam.status().message == "0 of 3 images left"
    with pytest.raises(DeviceError, match=r"replay camera L: no more images"):
        cam.capture()


def test_loop_starts_again(folder):
    cam = FolderCamera(folder, "right*", loop=True)
    names = [cam.capture().extra["source"].rsplit("/", 1)[-1] for _ in range(7)]
    assert names == ["right01.jpg", "right02.jpg", "right03.jpg"] * 2 + ["right01.jpg"]


def test_only_images_are_replayed(folder):
    cam = FolderCamera(folder)  # pattern "*": the .txt is skipped
    assert len(cam.files) == 6
    assert cam.preview() is None and cam.status().connected


def test_missing_folder_or_no_match(tmp_path, folder):
    with pytest.raises(InputError, match="does not exist"):
        FolderCamera(tmp_path / "nope")
    with pytest.raises(InputError, match=r"has no images matching 'side\*'"):
        FolderCamera(folder, "side*")


def test_file_removed_after_start_is_a_device_error(folder):
    cam = FolderCamera(folder, "left*", name="L")
    (folder / "left01.png").unlink()
    with pytest.raises(DeviceError, match="replay camera L: cannot read .*left01.png"):
        cam.capture()


def test_null_projector():
    p = NullProjector()
    assert isinstance(p, Projector)
    slide = np.zeros((4, 4), np.uint8)
    p.show(slide)
    assert p.last is slide
    p.black()
    assert p.last is None
