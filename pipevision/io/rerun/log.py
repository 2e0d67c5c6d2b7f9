"""Rerun logging of detections: images, masks, lines, the 3D pipe, the arm and the pose over time.

Entity layout (the 3D root `world` is the LEFT camera frame `cam`, x right, y down, z forward):

| entity | what |
|---|---|
| `world/left`, `world/right` | frusta (Pinhole, the rig's K), the right one posed by T_cam_right |
| `world/{left,right}/image` | the images, UNDISTORTED (so the Pinhole's K fits them) |
| `world/{left,right}/masks` | ROI (class 1) and arm (class 2) masks, RGBA PNG; 0 transparent |
| `world/{left,right}/lines/{fitted,tracked,axis}` | image lines (straight: undistorted pixels) |
| `world/{left,right}/legend` | the colours of the mask classes and line kinds |
| `world/pipe/estimated`, `world/pipe/axis` | the estimated pipe (cylinder), or its axis only |
| `world/pipe/truth` | the true pipe (simulation) |
| `world/arm` | the arm's links (joint origins) at the frame's joint angles |
| `pose/{x,y,z,range,detected}`, `pose/truth/...` | time series in `cam` [m] |

Timelines: `stamp` (the left image's time; the one the blueprint shows) and `frame`.

The camera subtree's root is `RerunLogger(root=...)` ("world" above): a deeper path such as
`world/vehicle/cam` puts it into a larger scene (the mission's NED world), posed with
`log_pose`; `log_scalars`, `log_text`, `log_strips3d`, `log_arm` and `clear` log anything else
on the same `stamp` timeline. The layout is `pipevision.io.rerun.blueprint`'s. A saved
recording is compacted when it is closed (`rerun rrd optimize`), so that it opens fast.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from datetime import timedelta
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import rerun as rr

from pipevision.errors import UsageError
from pipevision.io.rerun.blueprint import (
    LINE_COLORS,
    LINE_WIDTH_UI,
    MASK_CLASSES,
    Eye,
    annotation_context,
    blueprint,
    legend,
)
from pipevision.io.rerun.draw import (
    Undistorter,
    cylinder,
    detection_overlays,
    line_segment,
    mask_png,
    segmentation,
)
from pipevision.io.rerun.entities import EntityLogging, TrackedStream
from pipevision.io.rerun.view import optimize_recording, serve_web, stop_group
from pipevision.vision.frame import StereoFrame
from pipevision.vision.frame_source import FrameTruth

if TYPE_CHECKING:
    from pipevision.robot import RobotModel
    from pipevision.stereo import StereoRig

__all__ = ["RerunLogger", "detection_overlays"]


class RerunLogger(EntityLogging):
    """Logs frames and results into one rerun recording (a file, a web viewer or a server).

    Args:
        target: a path ending in .rrd (saved), "web" (a web viewer served on 127.0.0.1 until
            `close`; its URL is in `url`), or a `rerun+http://...` URL of a running viewer.
        rig: the stereo rig (frusta, undistortion, lines); None: raw images only.
        robot: a `pipevision.robot.RobotModel` for the arm; None: loaded when a frame has q_arm
            (pass False to never draw the arm).
        pipe_length_m: length drawn for the estimated pipe [m].
        jpeg_quality: images are JPEG-compressed in the recording (None: raw).
        app_id: the rerun application id.
        root: entity path of the LEFT camera frame `cam`, the root of everything `log_frame`
            draws ("world": the 3D scene is the cam frame). A deeper path (e.g.
            "world/vehicle/cam") puts the cameras into a larger scene posed with `log_pose`.
        scene_origin: origin of the blueprint's 3D view (default: `root`).
        series: extra time-series views of the blueprint, (name, origin entity path).
        stamps: how `stamp` timeline values are shown: "timestamp" (ns since the epoch, as
            bags record them) or "duration" (ns since the start, as simulations count).
        flush_tick_s: how long the SDK gathers rows into one chunk [s] (None: rerun's 0.2 s);
            a live viewer lags by it. Saved files are compacted on `close` anyway.
        eye: the 3D view's starting eye (see `pipevision.io.rerun.blueprint.blueprint`).
        optimize: compact a saved recording's chunks on `close` (`rerun rrd optimize`).
    """

    def __init__(
        self,
        target: str | Path,
        rig: StereoRig | None = None,
        robot: RobotModel | Literal[False] | None = None,
        pipe_length_m: float = 1.0,
        jpeg_quality: int | None = 80,
        app_id: str = "pipevision",
        *,
        root: str = "world",
        scene_origin: str | None = None,
        series: Sequence[tuple[str, str]] = (),
        stamps: str = "timestamp",
        flush_tick_s: float | None = None,
        eye: Eye | None = None,
        optimize: bool = True,
    ) -> None:
        if stamps not in ("timestamp", "duration"):
            raise UsageError(f"stamps must be 'timestamp' or 'duration', got {stamps!r}")
        self.root, self.stamps = root.strip("/"), stamps
        batcher = (
            None
            if flush_tick_s is None
            else rr.ChunkBatcherConfig(flush_tick=timedelta(seconds=flush_tick_s))
        )
        self.rec = TrackedStream(app_id, batcher_config=batcher)
        self.url: str | None = None
        target = str(target)
        size = None if rig is None else (int(rig.left.width), int(rig.left.height))
        bp = blueprint(self.root, scene_origin, series, eye, size)
        self._server: Any = None
        if target == "web":  # a local server (127.0.0.1), stopped on close
            self._server, grpc_url, self.url = serve_web()
            self.rec.connect_grpc(grpc_url, default_blueprint=bp)
        elif target.startswith("rerun"):
            self.rec.connect_grpc(target, default_blueprint=bp)
        elif target.endswith(".rrd"):
            Path(target).parent.mkdir(parents=True, exist_ok=True)
            self.rec.save(target, default_blueprint=bp)
        else:
            raise UsageError(
                f"--rerun {target!r}: expected a FILE.rrd, 'web', or a rerun+http:// viewer URL"
            )
        self.target, self.optimize = target, optimize and target.endswith(".rrd")
        self.rig, self.robot = rig, robot
        self.pipe_length_m, self.jpeg_quality = pipe_length_m, jpeg_quality
        self._undistort = (
            {} if rig is None else {"left": Undistorter(rig.left), "right": Undistorter(rig.right)}
        )
        self._static()

    def _static(self) -> None:
        log = self.rec.log
        log(self.root, rr.ViewCoordinates.RDF, static=True)
        log(self.root, annotation_context(), static=True)
        if self.rig is None:
            return
        for side, cam, T in (
            ("left", self.rig.left, np.eye(4)),
            ("right", self.rig.right, self.rig.T_left_right),
        ):
            path = f"{self.root}/{side}"
            log(path, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]), static=True)
            pinhole = rr.Pinhole(
                image_from_camera=cam.K,  # of the undistorted images logged below it
                resolution=[cam.width, cam.height],
                camera_xyz=rr.ViewCoordinates.RDF,
                image_plane_distance=0.3,
            )
            log(path, pinhole, static=True)
            log(f"{path}/legend", legend(cam.width, cam.height), static=True)

    def _image(self, side: str, img: np.ndarray) -> rr.Image | rr.EncodedImage:
        if side in self._undistort:
            img = self._undistort[side].image(img)
        image = rr.Image(img, color_model="BGR" if img.ndim == 3 else "L", draw_order=0.0)
        return image.compress(jpeg_quality=self.jpeg_quality) if self.jpeg_quality else image

    def log_frame(
        self,
        frame: StereoFrame,
        result: Mapping[str, Any] | None = None,
        *,
        truth: FrameTruth | None = None,
        masks: Mapping[str, np.ndarray] | None = None,
        lines: Mapping[str, Any] | None = None,
    ) -> None:
        """Log one pair and what was found in it.

        Args:
            frame: the pair (raw images, stamp, joints); with a rig they are logged undistorted.
            result: the `detect --json` object (None: images only). Its
                `diagnostics["lines"]`, if present, is used when `lines` is not given.
            truth: `pipevision.sim.render.truth.Truth` of a rendered pair (true pipe, series).
            masks: (H, W) bool masks of the raw images by "left/roi", "left/arm",
                "right/roi", "right/arm".
            lines: (N, 3) homogeneous undistorted-pixel lines by "left/fitted",
                "left/tracked", "right/fitted", "right/tracked" (docs/frames.md); an empty
                (0, 3) array clears that kind.
        """
        rec = self.rec
        self._set_stamp(int(frame.stamp_ns))
        rec.set_time("frame", sequence=int(frame.seq))
        rec.log(f"{self.root}/left/image", self._image("left", frame.left))
        rec.log(f"{self.root}/right/image", self._image("right", frame.right))
        if masks:
            self._masks(masks, frame.left.shape[:2])
        diag = (result or {}).get("diagnostics") or {}
        lines = (
            lines if lines is not None else diag.get("lines") if isinstance(diag, dict) else None
        )
        if lines and self.rig is not None:
            self._lines(lines)
        if result is not None:
            self._result(result)
        if truth is not None:
            self._truth(truth)
        if frame.q_arm is not None and self.robot is not False:
            self._arm(frame.q_arm)

    def _masks(self, masks: Mapping[str, np.ndarray], shape: tuple[int, ...]) -> None:
        for side in ("left", "right"):
            seg = segmentation(dict(masks), side, (shape[0], shape[1]), MASK_CLASSES)
            path = f"{self.root}/{side}/masks"
            if seg is None:
                self.rec.log(path, rr.Clear(recursive=False))
                continue
            if side in self._undistort:
                seg = self._undistort[side].labels(seg)
            png = mask_png(seg, MASK_CLASSES)  # colours of the AnnotationContext's classes
            self.rec.log(
                path, rr.EncodedImage(contents=png, media_type="image/png", draw_order=1.0)
            )

    def _lines(self, lines: Mapping[str, Any]) -> None:
        if self.rig is None:  # image lines need the cameras' sizes
            return
        for key, ls in lines.items():
            side, _, kind = str(key).partition("/")
            if side not in ("left", "right") or ls is None:
                continue
            cam = self.rig.left if side == "left" else self.rig.right
            strips = [
                s
                for s in (
                    line_segment(x, cam.width, cam.height)
                    for x in np.asarray(ls, float).reshape(-1, 3)
                )
                if s is not None
            ]
            color = LINE_COLORS.get(kind, (255, 255, 255))
            self.rec.log(
                f"{self.root}/{side}/lines/{kind or 'lines'}",
                rr.LineStrips2D(
                    strips, colors=[color], radii=rr.Radius.ui_points(LINE_WIDTH_UI), draw_order=2.0
                ),
            )

    def _result(self, result: Mapping[str, Any]) -> None:
        rec = self.rec
        T, p, d = result.get("T_cam_pipe"), result.get("axis_point"), result.get("axis_dir")
        radius = float(result.get("radius") or 0.05)
        detected = bool(result.get("detected"))
        rec.log("pose/detected", rr.Scalars(float(detected)))
        color = LINE_COLORS["axis"]
        if T is not None:
            T = np.asarray(T, float).reshape(4, 4)
            rec.log(
                f"{self.root}/pipe/estimated",
                cylinder(T[:3, 3], T[:3, 0], self.pipe_length_m, radius, color),
            )
            rec.log(f"{self.root}/pipe/axis", rr.Clear(recursive=False))
            for name, v in zip("xyz", T[:3, 3], strict=True):
                rec.log(f"pose/{name}", rr.Scalars(float(v)))
            rec.log("pose/range", rr.Scalars(float(np.linalg.norm(T[:3, 3]))))
        elif p is not None and d is not None:
            p, d = np.asarray(p, float), np.asarray(d, float)
            half = 0.5 * self.pipe_length_m * d
            rec.log(
                f"{self.root}/pipe/axis", rr.LineStrips3D([[p - half, p + half]], colors=[color])
            )
            rec.log(f"{self.root}/pipe/estimated", rr.Clear(recursive=False))
        else:
            rec.log(f"{self.root}/pipe/estimated", rr.Clear(recursive=False))
            rec.log(f"{self.root}/pipe/axis", rr.Clear(recursive=False))
        if diag := result.get("diagnostics"):
            text = (
                ", ".join(f"{k}={v}" for k, v in diag.items() if k != "lines")
                if isinstance(diag, dict)
                else str(diag)
            )
            rec.log("log/diagnostics", rr.TextLog(text, level="INFO" if detected else "WARN"))

    def _truth(self, truth: FrameTruth) -> None:
        for i, pipe in enumerate(truth.pipes):
            self.rec.log(
                f"{self.root}/pipe/truth/{i}",
                cylinder(pipe.axis_point, pipe.axis_dir, pipe.length, pipe.radius, (0, 220, 120)),
            )
        if truth.pipes:
            for name, v in zip("xyz", truth.pipes[0].T_cam_pipe[:3, 3], strict=True):
                self.rec.log(f"pose/truth/{name}", rr.Scalars(float(v)))

    def close(self) -> None:
        """Flush and close the recording; a saved one is then compacted (complete after this)."""
        self.rec.flush()
        self.rec.disconnect()
        if self._server is not None:
            stop_group(self._server)
        if self.optimize:
            optimize_recording(self.target)
