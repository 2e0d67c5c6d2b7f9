"""File-writing edge of the renderer: `pipevision render`."""

from __future__ import annotations

import json
import re
from pathlib import Path

import cv2
import numpy as np

from pipevision.calib_files import load_stereo, save_stereo
from pipevision.errors import ConfigError, OutputError
from pipevision.package_data import SIM_CALIB
from pipevision.sim.render.renderer import RenderedPair, Renderer
from pipevision.sim.render.scenario import ScenarioConfig, random_scene

DEFAULT_CALIB = SIM_CALIB  # the packaged simulated rig


def render_seeded(
    condition: str = "clear",
    seed: int = 0,
    calib: str | Path | None = None,
    binning: int = 1,
    cfg: ScenarioConfig | None = None,
) -> RenderedPair:
    """Render seed `seed` of the built-in scenario (scene and noise both follow the seed)."""
    if int(seed) != seed or seed < 0:
        raise ConfigError(f"render seed must be a whole number >= 0, got {seed}")
    rig = load_stereo(calib or DEFAULT_CALIB)
    renderer = Renderer(rig, condition, binning=binning)
    scene = random_scene(np.random.default_rng(seed), renderer.robot.T_vehicle_cam, cfg=cfg)
    return renderer.render(scene, seed=seed)


def write_pair(pair: RenderedPair, out: str | Path) -> Path:
    """Write left.png, right.png, truth.json, the masks and the calibration folder into `out`."""
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:  # FileExistsError: `out` is a file; NotADirectoryError: a parent is
        raise OutputError(
            f"cannot create the output folder {out} ({err.strerror or err}); "
            "pass a new folder name (not an existing file)"
        ) from err
    for name, img in (("left.png", pair.left), ("right.png", pair.right)):
        if not cv2.imwrite(str(out / name), img):
            raise OutputError(f"could not write {out / name}; check the folder is writable")
    for side, cam_truth in (("left", pair.truth.left), ("right", pair.truth.right)):
        cv2.imwrite(
            str(out / f"{side}_pipe_mask.png"), cam_truth.pipe_mask(0).astype(np.uint8) * 255
        )
        cv2.imwrite(str(out / f"{side}_arm_mask.png"), cam_truth.arm_mask.astype(np.uint8) * 255)
    save_stereo(pair.rig, out / "calib")
    (out / "truth.json").write_text(dumps_compact(pair.truth.to_json()))
    return out


def dumps_compact(doc: object) -> str:
    """JSON with one line per innermost list (matrix rows stay on a line)."""
    text = json.dumps(doc, indent=1)
    return re.sub(
        r"\[\s+([^\[\]{}]*?)\s+\]", lambda m: "[" + " ".join(m.group(1).split()) + "]", text
    )


def render_to_folder(
    out: str | Path,
    condition: str = "clear",
    seed: int = 0,
    calib: str | Path | None = None,
    binning: int = 1,
    cfg: ScenarioConfig | None = None,
) -> Path:
    """Render one seeded pair and write it (see `write_pair`); returns the folder."""
    return write_pair(render_seeded(condition, seed, calib, binning, cfg), out)
