"""Physical sense of a calibration result: what no real rig gives is refused before it is written.

A solver converges on whatever it is given: a board's square in millimetres where metres are
meant scales the whole rig by 1000 ("baseline 280 m"), joint angles in degrees put the board
kilometres from where the camera sees it, in-air lenses of another rig make the flat-port fit
worse than no ports at all. Each check below returns the doubts it has about a result, each a
sentence with the figure and its likely cause; `refuse_implausible` turns them into an
`ImplausibleCalibration` (exit 1, nothing written) unless the user insists
(`--accept-implausible`: written, with the doubts in the summary and report.json). A result
holding NaN or inf is refused even then: no file could use it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pipevision.calibration.corners import Board
from pipevision.calibration.flat_port import FlatPortCalibration
from pipevision.calibration.stereo_calib import StereoCalibration
from pipevision.calibration.system_calib import SystemCalibration
from pipevision.errors import ImplausibleCalibration
from pipevision.stereo import MAX_BASELINE_M, swapped_cameras

# MAX_BASELINE_M: a stereo rig's baseline (under 1 mm: stereo_calib refuses it)
MAX_BOARD_ERROR_M = 0.05  # hand-eye: median board centre error (good is a few mm)
MAX_MOUNT_DISTANCE_M = 10.0  # hand-eye: the camera's distance from its mount's origin
MAX_PORT_DISTANCE_M = 0.1  # flat ports: the lens centre's distance d0 from the glass
MAX_SQUARE_M = 0.5  # a checkerboard square larger than this is most likely not in metres
# flat ports: refused when the refracted RMS exceeds the in-water pinhole's by more than this
# factor and offset (two fits of the same corners with other free parameters: a port model that
# fits as well may come out a little above it)
PORT_RMS_FACTOR, PORT_RMS_OFFSET_PX = 1.1, 0.05

_SQUARE_HINT = "is --square in metres (0.04 for 40 mm squares)?"


def _non_finite(what: str, *arrays: object) -> list[str]:
    bad = [a for a in arrays if not np.all(np.isfinite(np.asarray(a, float)))]
    return [f"{what} holds NaN or inf: the solver diverged"] if bad else []


def stereo_doubts(cal: StereoCalibration, board: Board) -> list[str]:
    """Why a stereo calibration makes no physical sense (empty when it does)."""
    rig = cal.rig
    cams = (rig.left, rig.right)
    doubts = _non_finite(
        "the stereo result",
        rig.T_right_left,
        cal.rms_px,
        *(c.K for c in cams),
        *(c.D for c in cams),
    )
    if doubts:
        return doubts
    hint = _SQUARE_HINT if board.square_m > MAX_SQUARE_M else ""
    if rig.baseline > MAX_BASELINE_M:
        doubts.append(
            f"baseline {rig.baseline:.4g} m is beyond any stereo rig's (> {MAX_BASELINE_M:g} m): "
            + (hint or "is --square the side of one square in metres?")
        )
    left_by = swapped_cameras(rig)
    if left_by:
        doubts.append(
            f"the right camera is {left_by:.4g} m to the left of the left camera (right.yaml's "
            "projection Tx > 0): are --left and --right swapped?"
        )
    return doubts  # a baseline under 1 mm is refused by the calibration itself (one camera twice)


def system_doubts(cal: SystemCalibration, board: Board, poses_unit: str = "m") -> list[str]:
    """Why a system (hand-eye) calibration makes no physical sense (empty when it does)."""
    r = cal.result
    doubts = _non_finite(
        "the hand-eye result", r.T_mount_cam, r.T_mount_board, r.board_error_m, r.board_angle_rad
    )
    if doubts:
        return [doubts[0] + ": are the joints in radians and the poses' unit right?"]
    causes = [
        "are the joint angles in radians (not degrees)?",
        f"is --poses-unit right (the poses were read in {poses_unit!r})?",
        "does --pattern/--square describe the board on the wrist"
        + (f" ({_SQUARE_HINT})" if board.square_m > MAX_SQUARE_M else "?"),
    ]
    med = float(np.median(r.board_error_m))
    if med > MAX_BOARD_ERROR_M:
        doubts.append(
            f"median board centre error {med * 1e3:.4g} mm is beyond centimetres "
            f"(> {MAX_BOARD_ERROR_M * 1e3:g} mm): " + " ".join(causes)
        )
    dist = float(np.linalg.norm(r.T_mount_cam[:3, 3]))
    if dist > MAX_MOUNT_DISTANCE_M:
        doubts.append(
            f"the camera is {dist:.4g} m from its mount (> {MAX_MOUNT_DISTANCE_M:g} m): "
            + " ".join(causes)
        )
    return doubts


def flat_port_doubts(flat: FlatPortCalibration, cal: StereoCalibration) -> list[str]:
    """Why a flat-port fit is worse than no ports or places a port where none can be."""
    cams = (("left", flat.housing.left), ("right", flat.housing.right))
    doubts = _non_finite(
        "the flat-port result",
        flat.rms_px,
        flat.housing.T_right_left,
        *(c.port.d0_m for _, c in cams),
    )
    if doubts:
        return doubts
    lenses = (
        "are the in-air images (--air-calib) of this rig, with the same lenses and focus?"
        if not flat.lens_estimated
        else "give the lenses' in-air calibration (--air-calib)"
    )
    if flat.rms_px > PORT_RMS_FACTOR * cal.rms_px + PORT_RMS_OFFSET_PX:
        doubts.append(
            f"the flat-port model fits worse than the in-water pinhole (refracted RMS "
            f"{flat.rms_px:.3f} px against {cal.rms_px:.3f} px): {lenses}"
        )
    for side, cam in cams:
        d0 = cam.port.d0_m
        if not 0.0 <= d0 <= MAX_PORT_DISTANCE_M:
            doubts.append(
                f"{side} port distance {d0 * 1e3:.4g} mm is outside 0-{MAX_PORT_DISTANCE_M * 1e3:g}"
                f" mm: {lenses}"
            )
    return doubts


def refuse_implausible(doubts: Sequence[str], accept: bool, what: str) -> list[str]:
    """Raise on doubts unless `accept` (then return them, to be shown); NaN is never accepted."""
    if not doubts:
        return []
    diverged = any("NaN or inf" in d for d in doubts)
    if accept and not diverged:
        return list(doubts)
    tail = (
        "nothing was written"
        if diverged
        else "nothing was written; --accept-implausible writes it anyway"
    )
    raise ImplausibleCalibration(
        f"{what} makes no physical sense: " + "; ".join(doubts) + f" ({tail})"
    )
