"""The renderer as a frame source: `RenderSource`, and `make_sample_bag` (its pairs in a bag).

`RenderSource` is a `FrameSource` (`pipevision.vision.frame_source`): iterate it for `StereoFrame`s.
"""

from __future__ import annotations

import dataclasses
import json
from collections import OrderedDict
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any, Self

import numpy as np

from pipevision.io.bags.writer import truth_path, write_stereo_bag
from pipevision.stereo import StereoRig
from pipevision.vision.frame import StereoFrame
from pipevision.vision.frame_source import SkippedPair

if TYPE_CHECKING:
    from pipevision.sim.render.scene import Scene
    from pipevision.sim.render.truth import Truth


class RenderSource:
    """Rendered stereo pairs of one seeded scene while the vehicle sways slowly above it.

    Frame i is rendered with the vehicle displaced by a few centimetres and degrees along a
    smooth path (so poses change over time) and sensor-noise seed `seed + i`. The truths of the
    last `keep_truths` frames are kept in `truths` (stamp_ns -> `pipevision.sim.render.truth.Truth`;
    each holds label and depth images, so an endless stream keeps only recent ones).

    Args:
        n: number of frames (None: endless).
        rig: the stereo rig (default: calib/sim scaled by `scale`).
        condition: water condition name.
        seed: scene seed; noise seeds follow it.
        scale: factor applied to the default rig (0.25 gives 323x241 images).
        period_ns: time between frames [ns]; stamps start at `start_ns`.
        sway_m, sway_deg: amplitude of the vehicle's motion [m], [deg].
        keep_truths: how many recent frames' truths `truths` holds.
        arm_step_rad: every arm joint turns by this per frame [rad] (0: the arm still).
        scenario: `ScenarioConfig` overrides (e.g. arm="reach").
    """

    def __init__(
        self,
        n: int | None = 10,
        rig: StereoRig | None = None,
        condition: str = "clear",
        seed: int = 0,
        scale: float = 0.25,
        period_ns: int = 100_000_000,
        start_ns: int = 1_700_000_000_000_000_000,
        sway_m: float = 0.03,
        sway_deg: float = 1.5,
        keep_truths: int = 64,
        arm_step_rad: float = 0.0,
        **scenario: Any,
    ) -> None:
        from pipevision.calib_files import load_stereo
        from pipevision.sim.render.files import DEFAULT_CALIB
        from pipevision.sim.render.renderer import Renderer
        from pipevision.sim.render.scenario import ScenarioConfig, random_scene

        if rig is None:
            rig = load_stereo(DEFAULT_CALIB)
            rig = rig.scaled(scale) if scale != 1.0 else rig
        self.renderer = Renderer(rig, condition)
        self.rig = self.renderer.out_rig
        cfg = ScenarioConfig(**scenario)
        self.scene = random_scene(
            np.random.default_rng(seed), self.renderer.robot.T_vehicle_cam, cfg=cfg
        )
        self.n, self.seed, self.period_ns, self.start_ns = n, seed, period_ns, start_ns
        self.sway_m, self.sway_rad = sway_m, np.deg2rad(sway_deg)
        self.truths: OrderedDict[int, Truth] = OrderedDict()
        self.keep_truths = keep_truths
        self.arm_step_rad = arm_step_rad
        self.faults: tuple[SkippedPair, ...] = ()  # every frame renders

    def close(self) -> None:
        """Nothing is held open between frames."""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __len__(self) -> int:
        if self.n is None:
            raise TypeError("an endless RenderSource has no length")
        return self.n

    def scene_at(self, i: int) -> Scene:
        """The scene of frame i: the vehicle moved along its sway path."""
        from pipevision.transforms import make_T, rot_z

        s = 2 * np.pi * i / 40.0
        dx, dy = self.sway_m * np.sin(s), self.sway_m * np.sin(0.7 * s + 1.0)
        T_move = make_T(rot_z(self.sway_rad * np.sin(0.5 * s)), [dx, dy, 0.0])
        T_world_vehicle = self.scene.T_world_vehicle @ T_move
        q = self.scene.q_arm
        if q is not None and self.arm_step_rad:
            q = np.asarray(q, float) + self.arm_step_rad * i
        return dataclasses.replace(self.scene, T_world_vehicle=T_world_vehicle, q_arm=q)

    def __iter__(self) -> Iterator[StereoFrame]:
        """Render and yield the frames (the truth of each is stored in `truths`)."""
        i = 0
        while self.n is None or i < self.n:
            scene = self.scene_at(i)
            pair = self.renderer.render(scene, seed=self.seed + i)
            t = self.start_ns + i * self.period_ns
            self.truths[t] = pair.truth
            while len(self.truths) > self.keep_truths:
                self.truths.popitem(last=False)
            yield StereoFrame(
                left=pair.left,
                right=pair.right,
                stamp_ns=t,
                q_arm=scene.q_arm,
                gravity_cam=pair.truth.gravity_cam,
                seq=i,
                source="render",
            )
            i += 1


def make_sample_bag(
    path: str | Path,
    n: int = 8,
    *,
    fmt: str = "mcap",
    image: str = "raw",
    encoding: str = "bgr8",
    seed: int = 0,
    scale: float = 0.25,
    condition: str = "clear",
    **kwargs: Any,
) -> Path:
    """Render `n` pairs (`RenderSource`) into a stereo bag, with their truth in a sidecar.

    The sidecar (`truth_path`) has one JSON line per pair: stamp_ns, seq, gravity_cam and the
    first pipe's T_cam_pipe, axis_point, axis_dir, end_points, radius and length (in `cam`).
    The IMU is written in the vehicle axes (FRD). Other keyword arguments go to
    `write_stereo_bag` (right_offset_ns, drop_right, namespace).
    """
    src = RenderSource(n=n, seed=seed, scale=scale, condition=condition, arm="reach")
    frames, truths = [], []
    for fr in src:  # `src.truths` keeps only the latest 64: take each truth as it is rendered
        frames.append(fr)
        truths.append(src.truths[fr.stamp_ns])
    R_vehicle_cam = src.renderer.robot.T_vehicle_cam[:3, :3]
    out = write_stereo_bag(
        path,
        frames,
        src.rig,
        fmt=fmt,
        image=image,
        encoding=encoding,
        R_imu_cam=R_vehicle_cam,
        **kwargs,
    )
    with truth_path(out).open("w") as f:
        for fr, tr in zip(frames, truths, strict=True):
            p = tr.pipes[0]
            doc = {
                "stamp_ns": fr.stamp_ns,
                "seq": fr.seq,
                "gravity_cam": tr.gravity_cam.tolist(),
                "T_cam_pipe": p.T_cam_pipe.tolist(),
                "axis_point": p.axis_point.tolist(),
                "axis_dir": p.axis_dir.tolist(),
                "end_points": p.end_points.tolist(),
                "radius": p.radius,
                "length": p.length,
            }
            f.write(json.dumps(doc) + "\n")
    return out
