"""Frame sources besides bags: a folder of image pairs, and the synthetic renderer.

Both are `FrameSource`s (`pipevision.vision.frame`): iterate them for `StereoFrame`s.
"""

from __future__ import annotations

import dataclasses
import re
from collections import OrderedDict
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from pipevision.errors import ImageError
from pipevision.io.images import read_bgr
from pipevision.vision.frame import StereoFrame

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm", ".pgm")
_DIGITS = re.compile(r"(\d+)")


def _images(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)


class ImageFolderSource:
    """Stereo pairs from a folder: `left/` and `right/` subfolders, or `left*`/`right*` files.

    Pairs are matched by sorted order (file names must sort alike on both sides). The stamp of
    pair i is the last number in the left file name when every name has one (e.g. a stamp in
    ns, `left_1700000000123456789.png`), else `i * period_ns`.

    Args:
        folder: the folder.
        period_ns: time between pairs when names carry no stamps [ns].
        gravity_cam: (3,) constant gravity direction in `cam`, or None.
        q_arm: (7,) constant arm joint angles [rad], or None.
        bit_depth: significant bits of 16-bit images (`read_bgr`; None: guessed, with a
            warning).
    """

    def __init__(
        self,
        folder: str | Path,
        period_ns: int = 100_000_000,
        gravity_cam: np.ndarray | None = None,
        q_arm: np.ndarray | None = None,
        bit_depth: int | None = None,
    ) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise ImageError(f"{self.folder}: image folder not found")
        if (self.folder / "left").is_dir() and (self.folder / "right").is_dir():
            lefts, rights = _images(self.folder / "left"), _images(self.folder / "right")
        else:
            files = _images(self.folder)
            lefts = [p for p in files if p.name.lower().startswith("left")]
            rights = [p for p in files if p.name.lower().startswith("right")]
        if not lefts or len(lefts) != len(rights):
            raise ImageError(
                f"{self.folder}: found {len(lefts)} left and {len(rights)} right images; expected "
                "equal counts in left/ and right/ subfolders, or files named left*.png / right*.png"
            )
        self.pairs = list(zip(lefts, rights, strict=True))
        nums = [_DIGITS.findall(p.stem) for p, _ in self.pairs]
        if all(nums) and len({int(n[-1]) for n in nums}) == len(nums):
            self.stamps_ns = [int(n[-1]) for n in nums]
        else:
            self.stamps_ns = [i * int(period_ns) for i in range(len(self.pairs))]
        self.gravity_cam, self.q_arm, self.bit_depth = gravity_cam, q_arm, bit_depth

    def __len__(self) -> int:
        return len(self.pairs)

    def __iter__(self) -> Iterator[StereoFrame]:
        """Yield the pairs in sorted order."""
        for i, ((lp, rp), t) in enumerate(zip(self.pairs, self.stamps_ns, strict=True)):
            yield StereoFrame(
                left=read_bgr(lp, self.bit_depth),
                right=read_bgr(rp, self.bit_depth),
                stamp_ns=t,
                q_arm=self.q_arm,
                gravity_cam=self.gravity_cam,
                seq=i,
                source=str(self.folder),
            )


class RenderSource:
    """Rendered stereo pairs of one seeded scene while the vehicle sways slowly above it.

    Frame i is rendered with the vehicle displaced by a few centimetres and degrees along a
    smooth path (so poses change over time) and sensor-noise seed `seed + i`. The truths of the
    last `keep_truths` frames are kept in `truths` (stamp_ns -> `pipevision.sim.truth.Truth`;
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
        scenario: `ScenarioConfig` overrides (e.g. arm="reach").
    """

    def __init__(
        self,
        n: int | None = 10,
        rig: Any = None,
        condition: str = "clear",
        seed: int = 0,
        scale: float = 0.25,
        period_ns: int = 100_000_000,
        start_ns: int = 1_700_000_000_000_000_000,
        sway_m: float = 0.03,
        sway_deg: float = 1.5,
        keep_truths: int = 64,
        **scenario: Any,
    ) -> None:
        from pipevision.calib_files import load_stereo
        from pipevision.sim.render import Renderer
        from pipevision.sim.render_cli import DEFAULT_CALIB
        from pipevision.sim.scenario import ScenarioConfig, random_scene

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
        self.truths: OrderedDict[int, Any] = OrderedDict()
        self.keep_truths = keep_truths

    def __len__(self) -> int:
        if self.n is None:
            raise TypeError("an endless RenderSource has no length")
        return self.n

    def scene_at(self, i: int) -> Any:
        """The scene of frame i: the vehicle moved along its sway path."""
        from pipevision.transforms import make_T, rot_z

        s = 2 * np.pi * i / 40.0
        dx, dy = self.sway_m * np.sin(s), self.sway_m * np.sin(0.7 * s + 1.0)
        T_move = make_T(rot_z(self.sway_rad * np.sin(0.5 * s)), [dx, dy, 0.0])
        return dataclasses.replace(self.scene, T_world_vehicle=self.scene.T_world_vehicle @ T_move)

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
