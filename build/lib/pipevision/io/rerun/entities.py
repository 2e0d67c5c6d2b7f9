"""Rerun entities other than a detection's: time series, text, poses, 3D strips, the arm.

`EntityLogging` is the part of `pipevision.io.rerun.log.RerunLogger` that logs anything at a
given `stamp` (ns; shown as a timestamp or a duration, `RerunLogger(stamps=...)`), for callers
that record more than detections (the mission's NED scene, activations, velocities).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import rerun as rr


class TrackedStream(rr.RecordingStream):
    """A recording stream that remembers the entity paths logged into it.

    Rerun deprecates recursive clears (0.47: "log a flat clear on each entity instead"), so a
    subtree is cleared entity by entity, which needs the entities it holds.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.logged: set[str] = set()

    def log(self, entity_path: Any, entity: Any, *extra: Any, **kwargs: Any) -> None:
        """`rr.RecordingStream.log`, the path remembered."""
        path = entity_path if isinstance(entity_path, str) else "/".join(map(str, entity_path))
        self.logged.add(path.strip("/"))
        super().log(entity_path, entity, *extra, **kwargs)

    def under(self, path: str) -> list[str]:
        """The logged entity paths at `path` or below it, sorted."""
        root = path.strip("/")
        return sorted(p for p in self.logged if p == root or p.startswith(root + "/"))


class EntityLogging:
    """Logging of general entities into `self.rec` (set up by `RerunLogger`).

    Attributes used: `rec` (the `rr.RecordingStream`), `root` (entity path of the cam frame),
    `stamps` ("timestamp" or "duration"), `robot` (a `RobotModel`, None to load it, False:
    no arm).
    """

    rec: TrackedStream
    root: str
    stamps: str
    robot: Any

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
        """Clear `path` (and, `recursive`, every entity logged below it) from `stamp_ns` on."""
        self._at(stamp_ns)
        for entity in self.rec.under(path) if recursive else [path]:
            self.rec.log(entity, rr.Clear(recursive=False))
