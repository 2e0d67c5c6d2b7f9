"""The rerun viewer's layout: panels, the 3D eye, the mask classes and the legend's colours.

What `RerunLogger` draws is described in `pipevision.io.rerun.log`; this module only says how
the viewer arranges it when a recording opens:

- a column with both camera panels (image, masks, lines, legend),
- a column with the 3D view and the pipe position series (`/pose`),
- a third column with the caller's extra series (tab groups once there are more than three),
- the time panel on the `stamp` timeline (the time series' x axis), side panels collapsed.

The 3D view opens from an explicit eye (`Eye`): looking at the scene's points of interest
(the pipe and the vehicle or cameras) from above and to the side, at a distance that frames
them, instead of rerun's default eye, which can start inside the scene.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import rerun as rr
import rerun.blueprint as rrb

#: Mask classes of the segmentation images: (class id, label, RGBA). Class 0, the background,
#: is fully transparent, so the image outside the masks keeps its true colours.
MASK_CLASSES = (
    (0, "background", (0, 0, 0, 0)),
    (1, "ROI (pipe colour)", (255, 220, 0, 110)),
    (2, "arm (model mask)", (255, 60, 60, 140)),
)
#: Colours of the image lines by kind (see `RerunLogger.log_frame`).
LINE_COLORS = {
    "fitted": (0, 255, 0),
    "tracked": (255, 0, 255),
    "axis": (255, 140, 0),
}
#: Width of the image lines, in UI points: the same on screen at any image resolution.
LINE_WIDTH_UI = 1.5
#: The time panel's (and the time series') timeline.
TIMELINE = "stamp"


@dataclass(frozen=True)
class Eye:
    """Where the 3D view's eye starts, in the view origin's frame [m]."""

    position: tuple[float, float, float]  # eye position
    look_target: tuple[float, float, float]  # the point it looks at (and orbits around)
    up: tuple[float, float, float]  # the direction shown as up on screen


def eye_looking_at(
    P_origin: npt.ArrayLike,
    up: Sequence[float],
    *,
    side: Sequence[float] | None = None,
    elevation: float = 0.7,
) -> Eye:
    """An eye framing the points `P_origin` (N, 3), from above (`up`) and from one side.

    Args:
        P_origin: (N, 3) points of interest in the view origin's frame [m] (N >= 1).
        up: (3,) the scene's up direction in that frame (NED: (0, 0, -1); cam: (0, -1, 0)).
        side: (3,) the direction the eye looks from (default: across the line through the
            first and last point, so both stay side by side on screen).
        elevation: how far above the side direction the eye is, as a ratio (0.7: ~35 deg).

    Returns:
        An eye at 1.3x the points' extent (at least 1.5 m) from their centre.
    """
    P = np.asarray(P_origin, float).reshape(-1, 3)
    u = np.asarray(up, float) / np.linalg.norm(up)
    centre = P.mean(axis=0)
    if side is None:
        span = P[-1] - P[0]
        span -= (span @ u) * u  # horizontal part
        side_v = np.cross(u, span) if np.linalg.norm(span) > 1e-6 else np.cross(u, [1.0, 0, 0])
        if np.linalg.norm(side_v) < 1e-6:
            side_v = np.cross(u, [0.0, 1.0, 0.0])
    else:
        side_v = np.asarray(side, float)
    side_v = side_v / np.linalg.norm(side_v)
    d = side_v + elevation * u
    extent = float(np.linalg.norm(P.max(axis=0) - P.min(axis=0)))
    position = centre + max(1.3 * extent, 1.5) * d / np.linalg.norm(d)
    x, y, z = (float(v) for v in position)
    cx, cy, cz = (float(v) for v in centre)
    return Eye((x, y, z), (cx, cy, cz), (float(u[0]), float(u[1]), float(u[2])))


#: The eye of a detection recording, whose 3D view is the cam frame (x right, y down, z
#: forward): behind the cameras, above and to the left, looking 1.2 m ahead.
CAM_EYE = Eye(position=(-1.0, -1.1, -0.8), look_target=(0.0, 0.0, 1.2), up=(0.0, -1.0, 0.0))


def annotation_context() -> rr.AnnotationContext:
    """The mask classes (`MASK_CLASSES`) with their labels and colours."""
    return rr.AnnotationContext([(i, name, color) for i, name, color in MASK_CLASSES])


#: The legend dots' x, as a fraction of the image width (labels are centred on them).
LEGEND_X = 0.2


def legend(width: int, height: int) -> rr.Points2D:
    """A legend in a camera's image corner: one labelled dot per mask class and line kind.

    rerun centres a label on its dot, in UI points: dots at `LEGEND_X` of the width leave room
    for half a label (about 60 points) on the left of a panel showing the image 300 points wide
    or more, so the labels are not cut by the panel's edge.

    Args:
        width: image width [px].
        height: image height [px].
    """
    items = [(name, color[:3]) for i, name, color in MASK_CLASSES if i > 0]
    items += [(f"{kind} line", color) for kind, color in LINE_COLORS.items()]
    step = max(0.045 * height, 12.0)
    positions = [(LEGEND_X * width, 0.04 * height + k * step) for k in range(len(items))]
    return rr.Points2D(
        positions,
        colors=[c for _, c in items],
        labels=[n for n, _ in items],
        radii=rr.Radius.ui_points(5.0),
        show_labels=True,
        draw_order=10.0,
    )


def blueprint(
    root: str = "world",
    scene_origin: str | None = None,
    series: Sequence[tuple[str, str]] = (),
    eye: Eye | None = None,
    image_size: tuple[int, int] | None = None,
) -> rrb.Blueprint:
    """Both images beside the 3D view and the pose time series, on the `stamp` timeline.

    Args:
        root: entity path of the LEFT camera frame `cam` (see `RerunLogger`).
        scene_origin: origin of the 3D view (default: `root`, the cam frame).
        series: extra time-series views as (name, origin entity path), in a third column.
        eye: the 3D view's starting eye in the origin's frame (default: `CAM_EYE` when the
            origin is the cam frame, rerun's own otherwise).
        image_size: (width, height) [px] of the logged images: the camera panels open showing
            all of them, legend included (rerun's own bounds crop a panel narrower than the
            image's aspect); None: rerun's.
    """
    root = "/" + root.strip("/")
    if eye is None and scene_origin is None:
        eye = CAM_EYE
    controls = (
        None
        if eye is None
        else rrb.EyeControls3D(position=eye.position, look_target=eye.look_target, eye_up=eye.up)
    )
    scene = rrb.Spatial3DView(
        origin=scene_origin or root,
        contents=["$origin/**", f"- {root}/left/legend", f"- {root}/right/legend"],
        name="3D (cam frame)" if scene_origin is None else f"3D ({scene_origin.strip('/')})",
        eye_controls=controls,
    )
    bounds = (
        None
        if image_size is None
        else rrb.VisualBounds2D(x_range=[0.0, image_size[0]], y_range=[0.0, image_size[1]])
    )
    columns: list[Any] = [
        rrb.Vertical(
            rrb.Spatial2DView(origin=f"{root}/left", name="left camera", visual_bounds=bounds),
            rrb.Spatial2DView(origin=f"{root}/right", name="right camera", visual_bounds=bounds),
        ),
        rrb.Vertical(scene, rrb.TimeSeriesView(origin="/pose", name="pipe position in cam [m]")),
    ]
    views = [rrb.TimeSeriesView(origin=o, name=n) for n, o in series]
    if len(views) > 3:  # two stacked tab groups keep the plots readable
        half = (len(views) + 1) // 2
        columns.append(rrb.Vertical(rrb.Tabs(*views[:half]), rrb.Tabs(*views[half:])))
    elif views:
        columns.append(rrb.Vertical(*views))
    return rrb.Blueprint(
        rrb.Horizontal(*columns),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=TIMELINE),
    )
