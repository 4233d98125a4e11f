import numpy as np
import pytest

from bctscan.cli import main
from bctscan.io import read_image
from bctscan.rig import StripePattern, landmark_columns, render_slide


def _black_runs(row):
    """(start, length) of each run of black pixels in a 1-D 0/255 row."""
    black = np.concatenate([[False], row == 0, [False]])
    d = np.diff(black.astype(int))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return list(zip(starts, ends - starts))


def test_landmark_is_the_unique_widest_black_stripe():
    pattern = StripePattern(width=1920, height=64, period_px=12)
    runs = _black_runs(render_slide(pattern)[0])
    widths = sorted(w for _, w in runs)
    assert widths[-1] >= 2 * widths[-2], "landmark must be clearly wider than any other stripe"
    lo, hi = landmark_columns(pattern)
    assert (lo, hi - lo) in runs
    assert abs((lo + hi) / 2 - 960) < 2 * 12, "landmark should sit near the middle"
    # interior stripes (not clipped by the slide border) are exactly half a period
    assert set(widths[1:-2]) == {6}


def test_pattern_command_writes_slide(tmp_path, capsys):
    out = tmp_path / "slide.png"
    assert (
        main(["pattern", "-o", str(out), "--width", "800", "--height", "600", "--period", "16"])
        == 0
    )
    img = read_image(out)
    assert img.shape == (600, 800)
    assert set(np.unique(img)) == {0, 255}
    assert "landmark" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args, words",
    [
        (["--period", "2"], "period_px"),
        (["--width", "100", "--period", "40"], "fewer than 8 stripes"),
    ],
)
def test_pattern_command_rejects_bad_settings(tmp_path, capsys, args, words):
    out = tmp_path / "slide.png"
    assert main(["pattern", "-o", str(out), *args]) == 3
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err
    assert not out.exists()
