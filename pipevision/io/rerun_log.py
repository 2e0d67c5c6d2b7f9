"""Rerun logging of detections: images, masks, lines, the 3D pipe, the arm and the pose over time.

Entity layout (the 3D root `world` is the LEFT camera frame `cam`, x right, y down, z forward):

| entity | what |
|---|---|
| `world/left`, `world/right` | camera frusta (Pinhole), the right one posed by T_cam_right |
| `world/{left,right}/image` | the BGR images |
| `world/{left,right}/masks` | ROI (class 1) and arm (class 2) masks, as a segmentation image |
| `world/{left,right}/lines/{fitted,tracked}` | image lines, drawn through the lens distortion |
| `world/pipe/estimated`, `world/pipe/axis` | the estimated pipe (cylinder), or its axis only |
| `world/pipe/truth` | the true pipe (simulation) |
| `world/arm` | the arm's links (joint origins) at the frame's joint angles |
| `pose/{x,y,z,range,detected}`, `pose/truth/...` | time series in `cam` [m] |

Timelines: `stamp` (the left image's time) and `frame` (sequence number).

The camera subtree's root is `RerunLogger(root=...)` ("world" above): a deeper path such as
`world/vehicle/cam` puts it into a larger scene (the mission's NED world), posed with
`log_pose`; `log_scalars`, `log_text`, `log_strips3d`, `log_arm` and `clear` log anything else
on the same `stamp` timeline, and `blueprint(series=...)` adds time-series views.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from collections.abc import Mapping, Sequence
from datetime import timedelta
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from pipevision.errors import PipevisionError
from pipevision.vision.frame import StereoFrame

_CLASSES = [(1, "roi", (255, 200, 0, 110)), (2, "arm", (120, 120, 255, 140))]
_LINE_COLORS = {"fitted": (0, 255, 0), "tracked": (255, 0, 255), "axis": (255, 160, 0)}


def blueprint(
    root: str = "world",
    scene_origin: str | None = None,
    series: Sequence[tuple[str, str]] = (),
) -> rrb.Blueprint:
    """Both images beside the 3D view and the pose time series.

    Args:
        root: entity path of the LEFT camera frame `cam` (see `RerunLogger`).
        scene_origin: origin of the 3D view (default: `root`, the cam frame).
        series: extra time-series views as (name, origin entity path), in a third column.
    """
    root = "/" + root.strip("/")
    scene = rrb.Spatial3DView(
        origin=scene_origin or root,
        name="3D (cam frame)" if scene_origin is None else f"3D ({scene_origin.strip('/')})",
    )
    columns: list[Any] = [
        rrb.Vertical(
            rrb.Spatial2DView(origin=f"{root}/left", name="left camera"),
            rrb.Spatial2DView(origin=f"{root}/right", name="right camera"),
        ),
        rrb.Vertical(scene, rrb.TimeSeriesView(origin="/pose", name="pipe position in cam [m]")),
    ]
    views = [rrb.TimeSeriesView(origin=o, name=n) for n, o in series]
    if len(views) > 3:  # two stacked tab groups keep the plots readable
        half = (len(views) + 1) // 2
        columns.append(rrb.Vertical(rrb.Tabs(*views[:half]), rrb.Tabs(*views[half:])))
    elif views:
        columns.append(rrb.Vertical(*views))
    return rrb.Blueprint(rrb.Horizontal(*columns), collapse_panels=True)


def axis_lines(axis_point: Any, axis_dir: Any, rig: Any, kind: str = "axis") -> dict[str, Any]:
    """Image lines of a 3D line in `cam` (a pipe axis), for `RerunLogger.log_frame(lines=...)`.

    Args:
        axis_point: (3,) a point of the line in `cam` [m].
        axis_dir: (3,) its direction.
        rig: the stereo rig (`K` of each camera, `T_right_left`).
        kind: the line kind in the keys.

    Returns:
        "left/<kind>", "right/<kind>": (1, 3) homogeneous lines in undistorted pixels, scaled so
        that (a, b) is a unit normal (a u + b v + c = signed distance [px]).
    """
    X1 = np.asarray(axis_point, float).reshape(3)
    X2 = X1 + np.asarray(axis_dir, float).reshape(3)
    out = {}
    for side, cam, T in (("left", rig.left, np.eye(4)), ("right", rig.right, rig.T_right_left)):
        P1, P2 = (T[:3, :3] @ X + T[:3, 3] for X in (X1, X2))
        n = np.cross(P1, P2)  # normal of the plane through the line and the camera centre
        line = np.linalg.solve(np.asarray(cam.K, float).T, n)  # l = K^-T n
        out[f"{side}/{kind}"] = (line / np.linalg.norm(line[:2])).reshape(1, 3)
    return out


def _quat_z_to(d: np.ndarray) -> list[float]:
    """quat_xyzw of the shortest rotation taking +z onto the unit vector d."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(z, d))
    if c < -1 + 1e-12:
        return [1.0, 0.0, 0.0, 0.0]
    axis = np.cross(z, d)
    q = np.array([*axis, 1.0 + c])
    return (q / np.linalg.norm(q)).tolist()


def _cylinder(center: Any, d: Any, length: float, radius: float, color: tuple) -> rr.Cylinders3D:
    d = np.asarray(d, float) / np.linalg.norm(d)
    return rr.Cylinders3D(
        lengths=[length],
        radii=[radius],
        centers=[np.asarray(center, float)],
        quaternions=[rr.Quaternion(xyzw=_quat_z_to(d))],
        colors=[color],
        fill_mode="MajorWireframe",
    )


def line_points(line: Any, camera: Any, n: int = 24) -> np.ndarray | None:
    """(n, 2) distorted pixels along an undistorted-pixel line (a, b, c) inside the image."""
    a, b, c = (float(x) for x in np.asarray(line, float).reshape(3))
    w, h = camera.width, camera.height
    pts = []
    for u in (0.0, float(w)):
        if abs(b) > 1e-12:
            pts.append((u, -(a * u + c) / b))
    for v in (0.0, float(h)):
        if abs(a) > 1e-12:
            pts.append((-(b * v + c) / a, v))
    inside = np.array([p for p in pts if -1 <= p[0] <= w + 1 and -1 <= p[1] <= h + 1])
    if len(inside) < 2:
        return None
    p0 = inside[0]
    p1 = inside[int(np.argmax(np.linalg.norm(inside - p0, axis=1)))]
    uv = p0 + np.linspace(0.0, 1.0, n)[:, None] * (p1 - p0)
    K = camera.K
    xy = (uv - K[:2, 2]) / np.array([K[0, 0], K[1, 1]])
    xy_d = camera.distort(xy)
    return xy_d * np.array([K[0, 0], K[1, 1]]) + K[:2, 2]


def detection_overlays(raw: Any, shape: tuple[int, int]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(masks, lines) of a pipeline Detection for `RerunLogger.log_frame` (empty if unknown).

    Reads `raw.stereo2d`: the ROI and arm masks (resized to `shape` (H, W)) and the limb and
    terminal lines of each image; anything else gives empty dicts.
    """
    import cv2

    masks: dict[str, Any] = {}
    lines: dict[str, Any] = {}
    s2d = getattr(raw, "stereo2d", None)
    arm_masks = getattr(s2d, "arm_masks", (None, None))
    for side, arm in zip(("left", "right"), arm_masks, strict=True):
        if arm is not None:
            m = cv2.resize(np.asarray(arm, np.uint8), shape[::-1], interpolation=cv2.INTER_NEAREST)
            masks[f"{side}/arm"] = m.astype(bool)
        d = getattr(s2d, side, None)
        roi = getattr(getattr(d, "roi", None), "mask", None)
        if roi is not None:
            m = cv2.resize(np.asarray(roi, np.uint8), shape[::-1], interpolation=cv2.INTER_NEAREST)
            masks[f"{side}/roi"] = m.astype(bool)
        pl = getattr(d, "lines", None)
        if pl is not None:
            ls = [pl.upper.line, pl.lower.line, *(t.line for t in pl.terminals)]
            lines[f"{side}/fitted"] = np.asarray(ls, float)
    return masks, lines


class RerunLogger:
    """Logs frames and results into one rerun recording (a file, a web viewer or a server).

    Args:
        target: a path ending in .rrd (saved), "web" (a web viewer served from here; the URL is
            in `url`), or a `rerun+http://...` URL of a running viewer.
        rig: the stereo rig (frusta, line drawing); None: images only.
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
        flush_tick_s: how long the SDK gathers rows into one chunk [s] (None: rerun's 0.2 s).
            Longer ticks shrink files with many slow time series; a live viewer lags by it.
    """

    def __init__(
        self,
        target: str | Path,
        rig: Any = None,
        robot: Any = None,
        pipe_length_m: float = 1.0,
        jpeg_quality: int | None = 80,
        app_id: str = "pipevision",
        *,
        root: str = "world",
        scene_origin: str | None = None,
        series: Sequence[tuple[str, str]] = (),
        stamps: str = "timestamp",
        flush_tick_s: float | None = None,
    ) -> None:
        if stamps not in ("timestamp", "duration"):
            raise PipevisionError(f"stamps must be 'timestamp' or 'duration', got {stamps!r}")
        self.root, self.stamps = root.strip("/"), stamps
        batcher = (
            None
            if flush_tick_s is None
            else rr.ChunkBatcherConfig(flush_tick=timedelta(seconds=flush_tick_s))
        )
        self.rec = rr.RecordingStream(app_id, batcher_config=batcher)
        self.url: str | None = None
        target = str(target)
        bp = blueprint(self.root, scene_origin, series)
        if target == "web":
            self.url = self.rec.serve_grpc(default_blueprint=bp)
            rr.serve_web_viewer(connect_to=self.url, open_browser=False)
        elif target.startswith("rerun"):
            self.rec.connect_grpc(target, default_blueprint=bp)
        elif target.endswith(".rrd"):
            Path(target).parent.mkdir(parents=True, exist_ok=True)
            self.rec.save(target, default_blueprint=bp)
        else:
            raise PipevisionError(
                f"--rerun {target!r}: expected a FILE.rrd, 'web', or a rerun+http:// viewer URL"
            )
        self.target = target
        self.rig, self.robot = rig, robot
        self.pipe_length_m, self.jpeg_quality = pipe_length_m, jpeg_quality
        self._static()

    def _static(self) -> None:
        log = self.rec.log
        log(self.root, rr.ViewCoordinates.RDF, static=True)
        log(self.root, rr.AnnotationContext([(i, n, c) for i, n, c in _CLASSES]), static=True)
        if self.rig is None:
            return
        T_cam_right = self.rig.T_left_right
        for side, cam, T in (
            ("left", self.rig.left, np.eye(4)),
            ("right", self.rig.right, T_cam_right),
        ):
            log(
                f"{self.root}/{side}",
                rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]),
                static=True,
            )
            pinhole = rr.Pinhole(
                image_from_camera=cam.K,
                resolution=[cam.width, cam.height],
                camera_xyz=rr.ViewCoordinates.RDF,
                image_plane_distance=0.3,
            )
            log(f"{self.root}/{side}", pinhole, static=True)

    def _image(self, img: np.ndarray) -> Any:
        image = rr.Image(img, color_model="BGR")
        return image.compress(jpeg_quality=self.jpeg_quality) if self.jpeg_quality else image

    def log_frame(
        self,
        frame: StereoFrame,
        result: Mapping[str, Any] | None = None,
        *,
        truth: Any = None,
        masks: Mapping[str, np.ndarray] | None = None,
        lines: Mapping[str, Any] | None = None,
    ) -> None:
        """Log one pair and what was found in it.

        Args:
            frame: the pair (images, stamp, joints).
            result: the `detect --json` object (None: images only). Its
                `diagnostics["lines"]`, if present, is used when `lines` is not given.
            truth: `pipevision.sim.truth.Truth` of a rendered pair (true pipe, series).
            masks: (H, W) bool masks by "left/roi", "left/arm", "right/roi", "right/arm".
            lines: (N, 3) homogeneous undistorted-pixel lines by "left/fitted",
                "left/tracked", "right/fitted", "right/tracked" (docs/frames.md).
        """
        rec = self.rec
        self._set_stamp(int(frame.stamp_ns))
        rec.set_time("frame", sequence=int(frame.seq))
        rec.log(f"{self.root}/left/image", self._image(frame.left))
        rec.log(f"{self.root}/right/image", self._image(frame.right))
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
            seg = np.zeros(shape, np.uint8)
            for cls, name, _ in _CLASSES:
                m = masks.get(f"{side}/{name}")
                if m is not None:
                    seg[np.asarray(m, bool)] = cls
            rec_path = f"{self.root}/{side}/masks"
            self.rec.log(rec_path, rr.SegmentationImage(seg, opacity=0.5, draw_order=1.0))

    def _lines(self, lines: Mapping[str, Any]) -> None:
        for key, ls in lines.items():
            side, _, kind = str(key).partition("/")
            if side not in ("left", "right") or ls is None:
                continue
            cam = self.rig.left if side == "left" else self.rig.right
            strips = [
                p
                for p in (line_points(x, cam) for x in np.asarray(ls, float).reshape(-1, 3))
                if p is not None
            ]
            color = _LINE_COLORS.get(kind, (255, 255, 255))
            self.rec.log(
                f"{self.root}/{side}/lines/{kind or 'lines'}",
                rr.LineStrips2D(strips, colors=[color], radii=1.0, draw_order=2.0),
            )

    def _result(self, result: Mapping[str, Any]) -> None:
        rec = self.rec
        T, p, d = result.get("T_cam_pipe"), result.get("axis_point"), result.get("axis_dir")
        radius = float(result.get("radius") or 0.05)
        detected = bool(result.get("detected"))
        rec.log("pose/detected", rr.Scalars(float(detected)))
        if T is not None:
            T = np.asarray(T, float).reshape(4, 4)
            rec.log(
                f"{self.root}/pipe/estimated",
                _cylinder(T[:3, 3], T[:3, 0], self.pipe_length_m, radius, (255, 160, 0)),
            )
            rec.log(f"{self.root}/pipe/axis", rr.Clear(recursive=False))
            for name, v in zip("xyz", T[:3, 3], strict=True):
                rec.log(f"pose/{name}", rr.Scalars(float(v)))
            rec.log("pose/range", rr.Scalars(float(np.linalg.norm(T[:3, 3]))))
        elif p is not None and d is not None:
            p, d = np.asarray(p, float), np.asarray(d, float)
            half = 0.5 * self.pipe_length_m * d
            rec.log(
                f"{self.root}/pipe/axis",
                rr.LineStrips3D([[p - half, p + half]], colors=[(255, 160, 0)]),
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

    def _truth(self, truth: Any) -> None:
        for i, pipe in enumerate(truth.pipes):
            self.rec.log(
                f"{self.root}/pipe/truth/{i}",
                _cylinder(pipe.axis_point, pipe.axis_dir, pipe.length, pipe.radius, (0, 220, 120)),
            )
        if truth.pipes:
            for name, v in zip("xyz", truth.pipes[0].T_cam_pipe[:3, 3], strict=True):
                self.rec.log(f"pose/truth/{name}", rr.Scalars(float(v)))

    def _arm(self, q_arm: np.ndarray) -> None:
        if self.robot is None:
            from pipevision.robot import RobotModel

            self.robot = RobotModel.load()
        from pipevision.transforms import invert_T

        T_cam_vehicle = invert_T(self.robot.T_vehicle_cam)
        fk = self.robot.fk(q_arm)
        chain = ["arm_base", *(f"arm_link_{i}" for i in range(1, 8)), "palm", "ee"]
        P_cam = np.array([(T_cam_vehicle @ fk[n])[:3, 3] for n in chain if n in fk])
        self.rec.log(
            f"{self.root}/arm", rr.LineStrips3D([P_cam], colors=[(160, 160, 170)], radii=0.02)
        )

    # ---------------------------------------------------------------- general entities
    def _set_stamp(self, stamp_ns: int) -> None:
        if self.stamps == "duration":
            self.rec.set_time("stamp", duration=np.timedelta64(stamp_ns, "ns"))
        else:
            self.rec.set_time("stamp", timestamp=np.datetime64(stamp_ns, "ns"))

    def _at(self, stamp_ns: int | None) -> None:
        """Log what follows at `stamp_ns` only (None: at the time of the last call)."""
        if stamp_ns is not None:
            self.rec.reset_time()
            self._set_stamp(int(stamp_ns))

    def log_scalars(
        self, path: str, values: float | Mapping[str, float], stamp_ns: int | None = None
    ) -> None:
        """Time series: one number at `path`, or a mapping name -> number at `path/name`.

        `stamp_ns` puts the values on the `stamp` timeline only (not on `frame`); None logs at
        the time of the last call.
        """
        self._at(stamp_ns)
        items = values.items() if isinstance(values, Mapping) else [("", values)]
        for name, v in items:
            self.rec.log(f"{path}/{name}" if name else path, rr.Scalars(float(v)))

    def log_text(
        self, path: str, text: str, stamp_ns: int | None = None, level: str = "INFO"
    ) -> None:
        """A text log line (level "INFO", "WARN", "ERROR", ...) at `path`."""
        self._at(stamp_ns)
        self.rec.log(path, rr.TextLog(text, level=level))

    def log_pose(
        self,
        path: str,
        T_parent_child: Any,
        stamp_ns: int | None = None,
        *,
        static: bool = False,
        xyz: str | None = None,
    ) -> None:
        """Pose `T_parent_child` (4, 4) of the entity `path` in its parent entity's frame.

        `xyz` names the child frame's axes for the viewer ("RDF": camera, "FRD": NED or a
        vehicle's x forward, y starboard, z down).
        """
        T = np.asarray(T_parent_child, float).reshape(4, 4)
        kw = {"static": True} if static else {}
        if not static:
            self._at(stamp_ns)
        self.rec.log(path, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]), **kw)
        if xyz is not None:
            self.rec.log(path, getattr(rr.ViewCoordinates, xyz), **kw)

    def log_strips3d(
        self,
        path: str,
        strips: Any,
        stamp_ns: int | None = None,
        *,
        color: tuple[int, int, int] = (255, 255, 255),
        radius: float | None = None,
    ) -> None:
        """3D polylines at `path`: one (N, 3) array or a sequence of them, in its frame [m]."""
        self._at(stamp_ns)
        single = len(strips) > 0 and np.ndim(strips[0]) == 1  # one (N, 3) strip
        arr = [np.asarray(x, float).reshape(-1, 3) for x in ([strips] if single else strips)]
        self.rec.log(path, rr.LineStrips3D(arr, colors=[color], radii=radius))

    def log_arm(self, q_arm: Any, stamp_ns: int | None = None) -> None:
        """The arm's joint chain at the joint angles q_arm (7,) [rad] (in `root`, i.e. `cam`)."""
        if self.robot is False:
            return
        self._at(stamp_ns)
        self._arm(np.asarray(q_arm, float))

    def clear(self, path: str, stamp_ns: int | None = None, recursive: bool = True) -> None:
        """Clear `path` (and its children) from `stamp_ns` on."""
        self._at(stamp_ns)
        self.rec.log(path, rr.Clear(recursive=recursive))

    def close(self) -> None:
        """Flush and close the recording (the .rrd is complete after this)."""
        self.rec.flush()
        self.rec.disconnect()


def rerun_executable() -> str:
    """The `rerun` command of this environment (beside the Python executable, else on PATH)."""
    here = Path(sys.executable).parent / "rerun"
    found = str(here) if here.is_file() else shutil.which("rerun")
    if not found:
        raise PipevisionError("the `rerun` command is not installed; pip install rerun-sdk")
    return found


def verify_recording(path: str | Path) -> tuple[bool, str]:
    """Run `rerun rrd verify FILE`: (passed, its output).

    Passing needs exit code 0 and the file counted as verified: rerun 0.41 exits 0 with
    "0 files verified" for a file cut before its first message.
    """
    import re

    if not Path(path).is_file():
        raise PipevisionError(f"{path}: recording not found")
    proc = subprocess.run(
        [rerun_executable(), "rrd", "verify", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    text = (proc.stdout + proc.stderr).strip()
    m = re.search(r"(\d+) files? verified without error", text)
    return proc.returncode == 0 and m is not None and int(m.group(1)) >= 1, text


def view_recording(path: str | Path, web: bool = False, port: int | None = None) -> int:
    """Open a saved .rrd in the rerun viewer (native, or served to a browser with `web`)."""
    if not Path(path).is_file():
        raise PipevisionError(f"{path}: recording not found; pass a .rrd written with --rerun")
    cmd = [rerun_executable(), str(path)]
    if web:
        cmd.append("--web-viewer")
        if port is not None:
            cmd += ["--web-viewer-port", str(port)]
    return subprocess.call(cmd)
