"""Checkerboard corners: detection with sub-pixel refinement, grid symmetries, image reading.

Board frame: origin at the first inner corner, x along the rows of the pattern (`cols` corners),
y along its columns (`rows` corners), z into the board (right-handed, away from the camera when
the board faces it). Corner k sits at ((k % cols) * square, (k // cols) * square, 0), which is the
order cv2.findChessboardCorners returns for patternSize (cols, rows).

A checkerboard's corner grid maps onto itself under a 180 degree turn (and under 90 degree turns
when cols == rows), so the detector cannot always tell which corner is the first: `symmetries`
lists the alternatives, and the calibration steps that need a consistent labelling (the two
images of a stereo pair, the views of a hand-eye set) pick one with `align_to` or from motion.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from pipevision.errors import CalibrationError, ImageError

_CLASSIC_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
_SB_FLAGS = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)
_PARALLEL_MIN_IMAGES = 16  # below this, worker start-up costs more than it saves


@dataclass(frozen=True)
class Board:
    """A planar checkerboard: its inner-corner grid and square size."""

    cols: int  # inner corners along a row of the pattern (OpenCV patternSize width)
    rows: int  # inner corners along a column (patternSize height)
    square_m: float  # side of one square [m] (any unit works; lengths come out in it)

    def __post_init__(self) -> None:
        if self.cols < 2 or self.rows < 2 or int(self.cols) != self.cols:
            raise CalibrationError(
                f"board pattern needs at least 2x2 inner corners, got {self.cols}x{self.rows}"
            )
        if not (np.isfinite(self.square_m) and self.square_m > 0):
            raise CalibrationError(
                f"board square size must be a positive, finite length [m], got {self.square_m}"
            )

    @classmethod
    def parse(cls, pattern: str, square_m: float) -> Board:
        """Board from a "COLSxROWS" inner-corner pattern string such as "9x6"."""
        try:
            cols, rows = (int(s) for s in pattern.lower().split("x"))
        except ValueError as err:
            raise CalibrationError(
                f"pattern must be COLSxROWS inner corners such as 9x6, got {pattern!r}"
            ) from err
        return cls(cols, rows, float(square_m))

    @property
    def size(self) -> tuple[int, int]:
        """(cols, rows), OpenCV's patternSize."""
        return (self.cols, self.rows)

    @property
    def n_corners(self) -> int:
        """Number of inner corners."""
        return self.cols * self.rows

    def object_points(self) -> np.ndarray:
        """(N, 3) float32 corner positions in the board frame [m], in detection order."""
        P = np.zeros((self.n_corners, 3), np.float32)
        P[:, :2] = np.mgrid[0 : self.cols, 0 : self.rows].T.reshape(-1, 2) * self.square_m
        return P


@dataclass(frozen=True)
class Symmetry:
    """One way the corner grid maps onto itself.

    `perm` relabels corners: corners[perm] is the detection seen with the other labelling.
    `T_board_board` (4, 4) is the matching change of board frame: a pose T_cam_board computed
    with the original labelling becomes T_cam_board @ T_board_board with the new one.
    """

    perm: np.ndarray  # (N,) int
    T_board_board: np.ndarray  # (4, 4)


def symmetries(board: Board) -> list[Symmetry]:
    """The grid's self-maps: identity and the 180 degree turn (plus 90/270 when square)."""
    P = board.object_points().astype(float)
    W = (board.cols - 1) * board.square_m
    H = (board.rows - 1) * board.square_m
    cands = [(np.eye(2), np.zeros(2)), (-np.eye(2), np.array([W, H]))]
    if board.cols == board.rows:
        r90 = np.array([[0.0, -1.0], [1.0, 0.0]])
        cands += [(r90, np.array([W, 0.0])), (-r90, np.array([0.0, H]))]
    out = []
    for R2, t2 in cands:
        # new label k sits where old label perm[k] sat: P_old[perm[k]] = F(P_new[k])
        mapped = P[:, :2] @ R2.T + t2
        key = {tuple(np.round(p / board.square_m).astype(int)): i for i, p in enumerate(P[:, :2])}
        perm = np.array([key[tuple(np.round(m / board.square_m).astype(int))] for m in mapped])
        T = np.eye(4)
        T[:2, :2] = R2
        T[:2, 3] = t2
        out.append(Symmetry(perm, T))
    return out


@dataclass(frozen=True)
class Detection:
    """The board's inner corners found in one image."""

    path: str  # the image file
    corners: np.ndarray  # (N, 2) float32 sub-pixel corner positions (u, v) [px]
    image_size: tuple[int, int]  # (width, height) [px]
    method: str  # "classic" (findChessboardCorners + cornerSubPix) or "sb" (sector based)

    def relabelled(self, sym: Symmetry) -> Detection:
        """The same detection with the corner labels permuted by a grid symmetry."""
        return Detection(self.path, self.corners[sym.perm], self.image_size, self.method)


def read_gray(path: str | Path) -> np.ndarray:
    """Read an image file as (H, W) uint8 grey, or raise ImageError naming the file."""
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        if not Path(path).is_file():
            raise ImageError(f"image {path} does not exist")
        raise ImageError(f"cannot read image {path}: not an image format OpenCV can decode")
    return img


def subpix_window(corners: np.ndarray, board: Board) -> int:
    """Half-size of the cornerSubPix search window [px] for one view's rough corners.

    0.4 x the smallest corner spacing in the image, at most 11 (OpenCV's samples use a fixed
    11, ROS half the smallest spacing): a window that reaches the neighbouring corners' edges
    biases foreshortened views (OpenCV's left02.jpg: 1.2 px RMS with 11, 0.2 px with 8).
    """
    return int(np.clip(0.4 * _min_spacing(corners, board), 2, 11))


def _grid_basis(board: Board) -> np.ndarray:
    """(N, 10) cubic monomials of the normalised grid coordinates of every corner."""
    g = np.mgrid[0 : board.cols, 0 : board.rows].T.reshape(-1, 2).astype(float)
    g = (g - g.mean(axis=0)) / g.std(axis=0)
    return np.column_stack([g[:, 0] ** i * g[:, 1] ** j for i in range(4) for j in range(4 - i)])


def grid_prediction(
    corners: np.ndarray, board: Board, tol_px: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Where each corner should be, from a smooth map of the grid fitted to the other corners.

    A cubic polynomial from grid to image coordinates absorbs perspective and lens distortion
    over one board (a few tenths of a pixel on real images, up to ~2 px at the extreme corners
    of strongly distorted ones); corners farther than `tol_px` from the fit are dropped one at
    a time (the worst first, at most 30%) and the fit repeated.

    Returns:
        ((N, 2) predicted corners [px], (N,) bool: the corner was kept in the fit).
    """
    c = np.asarray(corners, float).reshape(-1, 2)
    A = _grid_basis(board)
    keep = np.ones(len(c), bool)
    while True:
        coef, *_ = np.linalg.lstsq(A[keep], c[keep], rcond=None)
        pred = A @ coef
        r = np.where(keep, np.linalg.norm(pred - c, axis=1), -1.0)
        worst = int(np.argmax(r))
        if r[worst] < tol_px or keep.sum() <= max(0.7 * len(c), A.shape[1] + 2):
            return pred, keep
        keep[worst] = False


def _min_spacing(corners: np.ndarray, board: Board) -> float:
    grid = corners.reshape(board.rows, board.cols, 2)
    d_row = np.linalg.norm(np.diff(grid, axis=1), axis=2).min()
    d_col = np.linalg.norm(np.diff(grid, axis=0), axis=2).min()
    return float(min(d_row, d_col))


def repair_corners(gray: np.ndarray, corners: np.ndarray, board: Board, win: int) -> np.ndarray:
    """Re-refine corners that stray from the grid fit, from the fit's prediction.

    cornerSubPix can settle on a wrong spot when its rough start is far off (a shadow over the
    board's edge) or its window is too wide for a foreshortened square; a second refinement
    from the prediction with half the window fixes that. The new position is kept only where
    it agrees better with the fit.
    """
    pred, keep = grid_prediction(corners, board)
    if keep.all():
        return corners
    bad = np.flatnonzero(~keep)
    half = max(win // 2, 2)
    start = pred[bad].astype(np.float32).reshape(-1, 1, 2)
    new = cv2.cornerSubPix(gray, start, (half, half), (-1, -1), _SUBPIX_CRITERIA).reshape(-1, 2)
    out = corners.copy()
    better = np.linalg.norm(new - pred[bad], axis=1) < np.linalg.norm(
        corners[bad] - pred[bad], axis=1
    )
    out[bad[better]] = new[better]
    return out


def grid_consistent(corners: np.ndarray, board: Board) -> bool:
    """No corner is farther from the grid fit than max(3 px, 0.2 x the corner spacing)."""
    pred, _ = grid_prediction(corners, board)
    limit = max(3.0, 0.2 * _min_spacing(corners, board))
    return bool(np.linalg.norm(pred - corners, axis=1).max() <= limit)


def find_corners(
    gray: np.ndarray,
    board: Board,
    path: str = "",
    subpix_window_px: int | None = None,
    check_grid: bool = True,
) -> Detection | None:
    """Find the board's inner corners in one grey image, refined to sub-pixel accuracy.

    Tries cv2.findChessboardCorners + cornerSubPix first (what ROS and OpenCV's samples use),
    re-refines corners that do not fit the grid (`grid_prediction`), then falls back to the
    sector-based detector (more tolerant of blur and low contrast, as in turbid water). A
    detection whose corners still do not form a smooth grid is rejected.

    Args:
        gray: (H, W) uint8 image.
        board: the checkerboard.
        path: the image's file, kept in the detection for messages and reports.
        subpix_window_px: cornerSubPix half-window [px]; None picks it per view
            (`subpix_window`).
        check_grid: repair and check the corners against the grid fit; False gives plain
            OpenCV (findChessboardCorners + cornerSubPix, then the SB detector if that fails).

    Returns:
        The detection, or None if the full pattern is not found.
    """
    size = (gray.shape[1], gray.shape[0])
    ok, c = cv2.findChessboardCorners(gray, board.size, flags=_CLASSIC_FLAGS)
    if ok and c is not None:
        win = subpix_window_px or subpix_window(c.reshape(-1, 2), board)
        c = cv2.cornerSubPix(gray, c, (win, win), (-1, -1), _SUBPIX_CRITERIA).reshape(-1, 2)
        if check_grid:
            c = repair_corners(gray, c, board, win)
        if not check_grid or grid_consistent(c, board):
            return Detection(path, c.astype(np.float32), size, "classic")
    ok, c = cv2.findChessboardCornersSB(gray, board.size, flags=_SB_FLAGS)
    if ok and c is not None:
        c = c.reshape(-1, 2)
        if not check_grid or grid_consistent(c, board):
            return Detection(path, c.astype(np.float32), size, "sb")
    return None


def _detect_file(args: tuple[str, Board, int | None, bool]) -> Detection | None:
    path, board, win, check = args
    return find_corners(read_gray(path), board, path, win, check)


def detect_files(
    paths: Sequence[str | Path],
    board: Board,
    workers: int = 2,
    progress: bool = True,
    desc: str = "corners",
    subpix_window_px: int | None = None,
    check_grid: bool = True,
) -> list[Detection | None]:
    """Detect the board in every image file, in parallel when there are many.

    Every file is read before any corner search, so an unreadable image fails fast with an
    ImageError naming it (and all the others that are unreadable).

    Args:
        paths: image files.
        board: the checkerboard.
        workers: processes to use when there are at least 16 images (1: never parallel).
        progress: show a tqdm progress bar.
        desc: the progress bar's label.
        subpix_window_px: cornerSubPix half-window [px]; None picks it per view.
        check_grid: repair and check the corners against the grid fit (see find_corners).

    Returns:
        One Detection (or None where the board is not found) per path, in order.
    """
    files = [str(p) for p in paths]
    bad = []
    for p in files:
        try:
            header = cv2.imread(p, cv2.IMREAD_REDUCED_GRAYSCALE_8)
        except cv2.error:
            header = None
        if header is None:
            bad.append(p)
    if bad:
        raise ImageError(
            f"{len(bad)} of {len(files)} images cannot be read: {', '.join(bad)}; "
            "remove them or fix the file list"
        )
    jobs = [(p, board, subpix_window_px, check_grid) for p in files]
    bar = tqdm(total=len(jobs), desc=desc, unit="img", disable=not progress, leave=False)
    try:
        if workers > 1 and len(jobs) >= _PARALLEL_MIN_IMAGES:
            # spawned, not forked: a fork copies OpenCV's thread-pool locks as they are, and a
            # lock held by one of its threads at that moment deadlocks the child in cv2
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
                out = []
                for det in pool.map(_detect_file, jobs, chunksize=2):
                    out.append(det)
                    bar.update()
                return out
        out = []
        for job in jobs:
            out.append(_detect_file(job))
            bar.update()
        return out
    finally:
        bar.close()


def align_to(det: Detection, ref: Detection, board: Board) -> Detection:
    """Relabel `det` so its corner order runs the same way as `ref`'s in the image.

    For the two images of a stereo pair: both cameras see the board turned almost the same
    way, so the labelling whose first-to-last and first-to-row-end directions best match the
    reference image's is the consistent one.
    """

    def dirs(c: np.ndarray) -> np.ndarray:
        v = np.array([c[-1] - c[0], c[board.cols - 1] - c[0]], dtype=float)
        return v / np.linalg.norm(v, axis=1, keepdims=True)

    d_ref = dirs(ref.corners)
    best = max(symmetries(board), key=lambda s: float(np.sum(dirs(det.corners[s.perm]) * d_ref)))
    return det.relabelled(best)
