"""From pipe measurements to the grasp task's references: tracking, then the goal pose.

The measurements (in `cam`) feed
`pipevision.vision.pose.pose_tracking.GraspPoseTracker` (MARIS' vTg:
the grasp point and the pipe axis in `vehicle`, predicted with the vehicle's odometry between
pairs). The grasp goal for the end-effector follows from the tracked point and axis:

- origin: the tracked grasp point (mid-pipe);
- y_ee along the axis (the sign that turns the gripper least), z_ee (the approach) gravity made
  orthogonal to the axis and tilted by `approach_tilt_rad` about the axis, away from the
  vehicle (the arm reaches forward and down, as at `Q_ARM_GRASP`), x_ee = y_ee x z_ee.

World-frame goals use the navigation's vehicle pose, as the KCL's configuration does, so the
navigation error cancels between the goal and the end-effector except for its growth since the
last accepted measurement.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipevision.mission.perception import PipeMeasurement
from pipevision.pipe_spec import PIPE_RADIUS_M
from pipevision.transforms import invert_T, make_T
from pipevision.vision.pose.cylinder import Axis
from pipevision.vision.pose.pose_tracking import GraspPoseTracker, TrackerConfig, TrackState


@dataclass(frozen=True)
class GraspGoal:
    """References of the grasp action's tasks (world: NED)."""

    T_world_grasp: np.ndarray  # (4, 4) end-effector goal
    p_world_target: np.ndarray  # (3,) point the camera keeps centred [m]
    age_s: float  # time since the last accepted measurement [s]


def axis_of(m: PipeMeasurement) -> Axis:
    """The measurement's axis as a `cylinder.Axis` (for axis-only tracker updates)."""
    assert m.axis_point is not None and m.axis_dir is not None and m.cov_axis is not None
    return Axis(
        point=m.axis_point,
        direction=m.axis_dir,
        cov=m.cov_axis,
        residuals=np.zeros(0),
        tilt_residuals=np.zeros(0),
        weights=np.zeros(0),
        chi2=0.0,
        dof=0,
        radius=PIPE_RADIUS_M,
        radius_fit=None,
        radius_sigma=None,
        radius_note="from a PipeMeasurement",
        n_planes=0,
        cameras_used="both",
        method="measurement",
        reference=np.zeros(3),
    )


def grasp_measurement(m: PipeMeasurement) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(p_grasp_cam (3,), direction into the pipe (3,), cov (6, 6)) at mid-pipe, or None."""
    if m.T_cam_pipe is None or m.cov_axis is None or m.end_point is None:
        return None
    p, u = m.T_cam_pipe[:3, 3], m.T_cam_pipe[:3, 0]
    half = float(np.linalg.norm(p - m.end_point))
    cov = m.cov_axis.copy()
    cov[:3, :3] += half**2 * cov[3:, 3:] + m.sigma_end_m**2 * np.outer(u, u)
    return p.copy(), u.copy(), cov


def grasp_pose(
    p_world: np.ndarray,
    axis_world: np.ndarray,
    T_world_vehicle: np.ndarray,
    R_world_ee: np.ndarray,
    approach_tilt_rad: float,
) -> np.ndarray:
    """(4, 4) end-effector goal on a pipe axis (module docstring), in `world`."""
    g = np.array([0.0, 0.0, 1.0])
    u = axis_world / np.linalg.norm(axis_world)
    gz = g - (g @ u) * u
    gz /= np.linalg.norm(gz)
    b = np.cross(u, gz)  # horizontal, across the pipe
    if b @ (T_world_vehicle[:3, 3] - p_world) < 0:
        b = -b  # from the pipe towards the vehicle
    c, s = np.cos(approach_tilt_rad), np.sin(approach_tilt_rad)
    z = c * gz - s * b
    x = c * b + s * gz
    y = np.cross(z, x)
    if y @ R_world_ee[:, 1] < 0:  # turn the wrist the short way: flip about z
        x, y = -x, -y
    return make_T(np.column_stack([x, y, z]), p_world)


class GraspTarget:
    """Tracks the pipe from measurements and gives the grasp goal in `world`."""

    def __init__(
        self,
        T_vehicle_cam: np.ndarray,
        approach_tilt_rad: float = 0.0,
        cfg: TrackerConfig | None = None,
    ) -> None:
        self.tracker = GraspPoseTracker(T_vehicle_cam, cfg=cfg)
        self.approach_tilt_rad = approach_tilt_rad
        self.state: TrackState | None = None
        self._T_prev: np.ndarray | None = None
        self._t_prev: float | None = None
        self.t_accepted = -np.inf  # last accepted measurement [s]
        self.n_accepted = 0

    def update(self, m: PipeMeasurement, T_world_vehicle: np.ndarray) -> TrackState:
        """Predict with the odometry since the last pair, then update with `m`."""
        odo = None if self._T_prev is None else invert_T(self._T_prev) @ T_world_vehicle
        dt = None if self._t_prev is None else m.t_s - self._t_prev
        grasp = axis = None
        if m.valid:
            grasp = grasp_measurement(m)
            axis = axis_of(m) if grasp is None else None
        st = self.tracker.step(odo, grasp=grasp, axis=axis, dt_s=dt)
        if m.valid and not st.event.startswith(("rejected", "miss")):
            self.t_accepted = m.t_s
            self.n_accepted += 1
        self.state, self._T_prev, self._t_prev = st, T_world_vehicle.copy(), m.t_s
        return st

    @property
    def valid(self) -> bool:
        """The track is confirmed (enough accepted full updates since its last reset)."""
        return self.state is not None and self.state.valid

    def goal(
        self, T_world_vehicle: np.ndarray, R_world_ee: np.ndarray, t_s: float
    ) -> GraspGoal | None:
        """The grasp references at the vehicle pose (navigation), None without a valid track."""
        st = self.state
        if st is None or not st.valid or st.position is None or st.direction is None:
            return None
        R, t = T_world_vehicle[:3, :3], T_world_vehicle[:3, 3]
        p = R @ st.position + t
        T = grasp_pose(p, R @ st.direction, T_world_vehicle, R_world_ee, self.approach_tilt_rad)
        return GraspGoal(T, p.copy(), t_s - self.t_accepted)
