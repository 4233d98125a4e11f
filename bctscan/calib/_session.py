"""An incremental stereo calibration, one board pair at a time, for the GUI wizard.

Examples
--------
>>> session = CalibrationSession(cols=9, rows=6, square_mm=25.0)   # doctest: +SKIP
>>> r = session.add_pair(left_img, right_img, "pair01")             # doctest: +SKIP
>>> r.ok, r.message                                                 # doctest: +SKIP
(True, 'board found in both images (1 good pair)')
>>> session.advice()                                                # doctest: +SKIP
['5 more pairs needed (at least 6; 12-20 give a better calibration)', ...]
>>> calib = session.calibrate()                                     # doctest: +SKIP
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, cast

import cv2
import numpy as np

from bctscan.calib._charuco import MIN_COMMON_CORNERS, CharucoSpec, _spread_ok, find_charuco
from bctscan.calib._corners import board_object_points, find_board
from bctscan.calib._format import StereoCalibration
from bctscan.calib._solve import (
    DEFAULT_ALPHA,
    DEFAULT_MAX_RMS_PX,
    DEFAULT_MIN_VIEWS,
    _check_board,
    solve_stereo,
)
from bctscan.calib._stereo import consistent_order
from bctscan.errors import CalibrationError, InputError

#: Image regions named in advice, as a 3x3 grid (row, col).
_REGIONS = {
    (0, 0): "top left",
    (0, 1): "top",
    (0, 2): "top right",
    (1, 0): "left side",
    (1, 1): "centre",
    (1, 2): "right side",
    (2, 0): "bottom left",
    (2, 1): "bottom",
    (2, 2): "bottom right",
}

#: Tilt (degrees between the board normal and the camera axis) the views should reach.
GOOD_TILT_DEG = 25.0

#: If no view's board covers more than this share of the picture, advise coming closer.
SMALL_BOARD_FRACTION = 0.05


@dataclass(frozen=True)
class PairResult:
    """What :meth:`CalibrationSession.add_pair` found.

    Attributes
    ----------
    name : str
    found_left, found_right : bool
        Whether the whole board was found in each image.
    message : str
        One plain-words sentence for the user.
    """

    name: str
    found_left: bool
    found_right: bool
    message: str

    @property
    def ok(self) -> bool:
        """True when the pair is usable (board found in both images).

        Returns
        -------
        bool
            ``found_left and found_right``.
        """
        return self.found_left and self.found_right


class CalibrationSession:
    """Collects chessboard pairs and calibrates from them.

    Parameters
    ----------
    cols, rows : int
        Inner corners (OpenCV pattern size).
    square_mm : float
    model, max_rms_px, min_views, alpha
        As for :func:`bctscan.calib.calibrate_stereo`.
    """

    def __init__(
        self,
        cols: int,
        rows: int,
        square_mm: float,
        *,
        model: str = "standard",
        max_rms_px: float = DEFAULT_MAX_RMS_PX,
        min_views: int = DEFAULT_MIN_VIEWS,
        alpha: float = DEFAULT_ALPHA,
    ) -> None:
        self.cols, self.rows, self.square_mm = _check_board(cols, rows, square_mm)
        self.model = model
        self.max_rms_px = max_rms_px
        self.min_views = min_views
        self.alpha = alpha
        self.image_size: tuple[int, int] | None = None
        # (name, left (N, 2), right (N, 2), board points (N, 3) mm) per good pair
        self._views: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]] = []
        self.charuco: CharucoSpec | None = None
        self.legacy: bool | None = None  # the ChArUco layout, fixed by the first good pair
        self._rejected: list[str] = []
        self._rms_cache: tuple[int, float | None] | None = None
        self._last: StereoCalibration | None = None

    @classmethod
    def for_charuco(cls, spec: CharucoSpec, **kwargs: Any) -> CalibrationSession:
        """A session for a ChArUco board: partial views count (the corners both cameras see).

        Parameters
        ----------
        spec : CharucoSpec
            The board (:func:`bctscan.calib.parse_charuco`).
        **kwargs
            ``model``, ``max_rms_px``, ``min_views``, ``alpha`` as for the chessboard.

        Returns
        -------
        CalibrationSession
            An empty session for that board.
        """
        session = cls(spec.cols - 1, spec.rows - 1, spec.square_mm, **kwargs)
        session.charuco = spec
        return session

    @property
    def board(self) -> dict[str, Any]:
        """The board as the calibration file records it.

        Returns
        -------
        dict
            ``{"cols", "rows", "square_mm"}`` for a chessboard; for ChArUco also ``"type"``,
            ``"marker_mm"``, ``"dictionary"`` and ``"legacy"``.
        """
        if self.charuco is None:
            return {"cols": self.cols, "rows": self.rows, "square_mm": self.square_mm}
        s = self.charuco
        return {
            "type": "charuco",
            "cols": s.cols,
            "rows": s.rows,
            "square_mm": s.square_mm,
            "marker_mm": s.marker_mm,
            "dictionary": s.dictionary,
            "legacy": bool(self.legacy),
        }

    # -- collecting -------------------------------------------------------------------------
    def add_pair(
        self, left_img: np.ndarray, right_img: np.ndarray, name: str | None = None
    ) -> PairResult:
        """Search one stereo pair for the board and keep it if found in both images.

        Parameters
        ----------
        left_img, right_img : (H, W) or (H, W, 3) uint8/uint16 ndarray
            As read by :func:`bctscan.io.read_image` (or decoded from a camera frame).
        name : str, optional
            Shown in messages and in the calibration's ``views_used``; default ``pairNN``.

        Returns
        -------
        PairResult
            Whether the board was found in each image, and what to tell the user.

        Raises
        ------
        InputError
            If the two images differ in size, or from earlier pairs' size.
        """
        name = name or f"pair{len(self._views) + len(self._rejected) + 1:02d}"
        size_l = (left_img.shape[1], left_img.shape[0])
        size_r = (right_img.shape[1], right_img.shape[0])
        if size_l != size_r:
            raise InputError(
                f"{name}: left image is {size_l[0]}x{size_l[1]} but right is "
                f"{size_r[0]}x{size_r[1]}; set both cameras to the same image size"
            )
        if self.image_size is not None and size_l != self.image_size:
            raise InputError(
                f"{name}: images are {size_l[0]}x{size_l[1]} but earlier pairs were "
                f"{self.image_size[0]}x{self.image_size[1]}; do not change the image size "
                "mid-calibration"
            )
        self.image_size = size_l
        if self.charuco is not None:
            return self._add_charuco(left_img, right_img, name)
        bl = find_board(left_img, self.cols, self.rows)
        br = find_board(right_img, self.cols, self.rows)
        if bl is not None and br is not None:
            obj = board_object_points(self.cols, self.rows, self.square_mm)
            self._views.append(
                (
                    name,
                    bl.corners,
                    consistent_order(bl.corners, br.corners, self.cols, self.rows),
                    obj,
                )
            )
            n = len(self._views)
            return PairResult(
                name, True, True, f"board found in both images ({n} good pair{'s' * (n != 1)})"
            )
        return self._not_found(
            name,
            bl is not None,
            br is not None,
            "the whole board must be inside both pictures, sharp and without glare",
        )

    def _not_found(self, name: str, in_left: bool, in_right: bool, advice: str) -> PairResult:
        """Reject a pair whose board was not found in one image or both, saying where."""
        where = (
            "either image"
            if not (in_left or in_right)
            else ("the left image" if not in_left else "the right image")
        )
        self._rejected.append(f"{name}: board not found in {where}")
        return PairResult(
            name, in_left, in_right, f"board not found in {where}: {advice}; this pair is not used"
        )

    def _add_charuco(self, left_img: np.ndarray, right_img: np.ndarray, name: str) -> PairResult:
        """The ChArUco pair: the corners found in both images, matched by id."""
        spec = cast(CharucoSpec, self.charuco)  # a ChArUco session
        fl, fr = find_charuco(left_img, spec), find_charuco(right_img, spec)
        layouts = [self.legacy] if self.legacy is not None else [False, True]

        def score(lay: bool) -> tuple[int, int]:  # corners both cameras see, then found at all
            vl, vr = fl[lay], fr[lay]
            seen = [len(v.ids) if v is not None else 0 for v in (vl, vr)]
            # both views exist when both saw corners
            both = len(np.intersect1d(cast(Any, vl).ids, cast(Any, vr).ids)) if min(seen) else 0
            return both, sum(seen)

        lay = max(layouts, key=score)
        vl, vr = fl[lay], fr[lay]
        if vl is None or vr is None:
            return self._not_found(
                name,
                vl is not None,
                vr is not None,
                "check the board's squares, sizes and dictionary, focus and glare",
            )
        all_obj = np.asarray(spec.board(lay).getChessboardCorners()).astype(np.float32)
        ids, il, ir = np.intersect1d(vl.ids, vr.ids, assume_unique=True, return_indices=True)
        if len(ids) < MIN_COMMON_CORNERS or not _spread_ok(all_obj[ids], spec.square_mm):
            self._rejected.append(f"{name}: only {len(ids)} corners seen in both images")
            return PairResult(
                name,
                True,
                True,
                f"only {len(ids)} corners seen by both cameras (at least {MIN_COMMON_CORNERS}, "
                "over two or more rows): move the board so that both cameras see more of it; "
                "this pair is not used",
            )
        self.legacy = lay
        self._views.append((name, vl.corners[il], vr.corners[ir], all_obj[ids]))
        n = len(self._views)
        layout = " (pre-4.6 layout)" if lay else ""
        return PairResult(
            name,
            True,
            True,
            f"{len(ids)} board corners found in both images{layout} ({n} good "
            f"pair{'s' * (n != 1)})",
        )

    def remove(self, name: str) -> None:
        """Forget a pair (e.g. the user deletes it in the wizard).

        Parameters
        ----------
        name : str
            The pair's name as given to :meth:`add_pair`.
        """
        self._views = [v for v in self._views if v[0] != name]
        self._rejected = [r for r in self._rejected if not r.startswith(f"{name}:")]
        self._rms_cache = None

    @property
    def good_pairs(self) -> list[str]:
        """Names of the pairs with the board found in both images, in the order added.

        Returns
        -------
        list of str
            Pair names.
        """
        return [v[0] for v in self._views]

    @property
    def rejected_pairs(self) -> list[str]:
        """``"name: reason"`` for every pair not used.

        Returns
        -------
        list of str
            One entry per pair.
        """
        return list(self._rejected)

    # -- calibrating ------------------------------------------------------------------------
    def running_rms(self) -> float | None:
        """Stereo RMS of a calibration on the good pairs so far (px), or None below 3 pairs.

        Cached until the next pair is added; no outlier rejection or refusal.

        Returns
        -------
        float or None
            The RMS, px; None with fewer than 3 good pairs or when the solve fails.
        """
        n = len(self._views)
        if self._rms_cache is not None and self._rms_cache[0] == n:
            return self._rms_cache[1]
        rms = None
        if n >= 3:
            try:
                cal = solve_stereo(
                    self._views,
                    self.cols,
                    self.rows,
                    self.square_mm,
                    cast(tuple[int, int], self.image_size),  # set by the first pair
                    model=self.model,
                    max_rms_px=np.inf,
                    min_views=3,
                    alpha=self.alpha,
                    require_determined=False,
                    board=self.board,
                )
                rms = cal.rms_px
                self._last = cal
            except CalibrationError:
                rms = None
        self._rms_cache = (n, rms)
        return rms

    def calibrate(self) -> StereoCalibration:
        """The calibration from all good pairs, with outlier rejection and the usual refusals.

        Returns
        -------
        StereoCalibration
            As :func:`bctscan.calib.calibrate_stereo` returns it.

        Raises
        ------
        CalibrationError
            Too few good pairs or RMS above ``max_rms_px`` (message says what to re-shoot).
        """
        if self.image_size is None:
            raise CalibrationError(
                f"no board pairs yet; shoot at least {self.min_views} (12-20 is better)"
            )
        return solve_stereo(
            self._views,
            self.cols,
            self.rows,
            self.square_mm,
            self.image_size,
            rejected=self._rejected,
            model=self.model,
            max_rms_px=self.max_rms_px,
            min_views=self.min_views,
            alpha=self.alpha,
            board=self.board,
        )

    # -- advice -----------------------------------------------------------------------------
    def _tilts(self) -> list[tuple[float, float]]:
        """(left-right turn, up-down tilt) in degrees of the board in each good left view."""
        if not self._views:
            return []
        w, h = cast(tuple[int, int], self.image_size)  # set by the first pair
        if self._last is not None:
            K = self._last.K1
        else:
            f = 1.2 * max(w, h)
            K = np.array([[f, 0, w / 2], [0, f, h / 2], [0, 0, 1.0]])
        out = []
        for _, pl, _, obj in self._views:
            ok, rvec, _ = cv2.solvePnP(obj, pl.reshape(-1, 1, 2).astype(np.float64), K, None)
            if not ok:
                continue
            n = cv2.Rodrigues(rvec)[0][:, 2]
            n = n if n[2] > 0 else -n
            out.append(
                (
                    float(np.degrees(np.arctan2(n[0], n[2]))),
                    float(np.degrees(np.arctan2(n[1], n[2]))),
                )
            )
        return out

    def advice(self) -> list[str]:
        """What to do next, in plain words, most important first; one line per advice.

        Looks at the number of good pairs, which parts of both pictures the board has
        covered, how far it was tilted either way, how much of the picture it filled, and the
        running RMS.

        Returns
        -------
        list of str
            Plain-language advice lines; when nothing is missing, the one line saying so.
        """
        tips: list[str] = []
        n = len(self._views)
        if n < self.min_views:
            tips.append(
                f"{self.min_views - n} more pair{'s' * (self.min_views - n != 1)} needed (at "
                f"least {self.min_views}; 12-20 give a better calibration)"
            )
        if n == 0:
            tips.append("hold the whole board inside both pictures, flat, still and evenly lit")
            return tips
        w, h = cast(tuple[int, int], self.image_size)  # set by the first pair
        missing = []
        for (r, c), label in _REGIONS.items():
            hit_l = any(
                np.any((pl[:, 1] * 3 // h == r) & (pl[:, 0] * 3 // w == c))
                for _, pl, _, _ in self._views
            )
            hit_r = any(
                np.any((pr[:, 1] * 3 // h == r) & (pr[:, 0] * 3 // w == c))
                for _, _, pr, _ in self._views
            )
            if not (hit_l and hit_r):
                missing.append(label)
        if missing:
            tips.append(
                "cover the image corners and edges: move the board so it also reaches the "
                + ", ".join(missing)
                + " of the pictures"
            )
        tilts = self._tilts()
        if tilts:
            turn = max(abs(t[0]) for t in tilts)
            nod = max(abs(t[1]) for t in tilts)
            if turn < GOOD_TILT_DEG and nod < GOOD_TILT_DEG:
                tips.append(
                    "tilt the board more: turn it about 30-45 degrees left, right, up and down"
                )
            elif turn < GOOD_TILT_DEG:
                tips.append(
                    "also turn the board left and right (about 30 degrees), not only up and down"
                )
            elif nod < GOOD_TILT_DEG:
                tips.append(
                    "also tilt the board up and down (about 30 degrees), not only left and right"
                )
        areas = []
        for _, pl, _, _ in self._views:
            hull = cv2.convexHull(pl.reshape(-1, 1, 2).astype(np.float32))
            areas.append(cv2.contourArea(hull) / float(w * h))
        if max(areas) < SMALL_BOARD_FRACTION:
            tips.append(
                "bring the board closer: it should fill a good part of the picture in some views"
            )
        rms = self.running_rms()
        if rms is not None and rms > 0.5 * self.max_rms_px:
            tips.append(
                f"the error is high ({rms:.2f} px): hold the board still and flat, focus sharply, "
                "avoid glare on the board"
            )
        if not tips:
            tips.append(f"enough good views ({n}); you can calibrate now")
        return tips
