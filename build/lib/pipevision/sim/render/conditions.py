"""Named water and lighting conditions of the synthetic renderer (DESIGN.md section 5).

Image formation follows Akkaynak & Treibitz (2018): per RGB channel,
``I = J exp(-beta_D z) + B_inf (1 - exp(-beta_B z))`` with ``z`` the range along the ray.
All triples here are in RGB order; the renderer converts to BGR at its output.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pipevision.errors import ConfigError

RGB = tuple[float, float, float]


@dataclass(frozen=True)
class Lamp:
    """A vehicle light, fixed in the vehicle frame (SNAME: x forward, y starboard, z down)."""

    position_vehicle: tuple[float, float, float]  # lamp centre in `vehicle` [m]
    direction_vehicle: tuple[float, float, float]  # beam axis in `vehicle` (need not be unit)
    intensity: float = 2.0  # radiance scale at 1 m on the beam axis (relative units)
    beam_half_angle_deg: float = 40.0  # angle at which the beam falls to half intensity


@dataclass(frozen=True)
class WaterCondition:
    """Water optics, light and sensor settings of one named condition."""

    name: str
    beta_D: RGB  # direct-signal attenuation coefficient per channel [1/m]
    beta_B: RGB  # backscatter coefficient per channel [1/m]
    B_inf: RGB  # veiling light (backscatter at infinite range) per channel, relative radiance
    ambient: float = 0.55  # downwelling diffuse light, relative irradiance (0 at night)
    sun: float = 0.55  # directional light from above (refracted sun), relative irradiance
    sun_dir_world: tuple[float, float, float] = (0.25, -0.15, 1.0)  # direction light travels (NED)
    lamps: tuple[Lamp, ...] = ()  # vehicle lights (night)
    exposure: float = 1.0  # multiplies the radiance before the sensor
    blur_px_per_m: float = 0.0  # Gaussian sigma of forward-scatter blur per metre of range [px/m]
    psf_sigma_px: float = 0.55  # lens + sensor point spread (Gaussian sigma) [px]
    full_well_e: float = 1500.0  # electrons at full scale: sets the shot noise
    read_noise: float = 0.004  # read noise, fraction of full scale
    vignetting: float = 1.0  # strength of the cos^4 fall-off (0 = none)
    extra: dict[str, float] = field(default_factory=dict)  # free-form notes for reports


_NIGHT_LAMPS = (
    Lamp((1.0, -0.45, 0.35), (0.64, 0.0, 0.77), intensity=2.2),
    Lamp((1.0, 0.45, 0.35), (0.64, 0.0, 0.77), intensity=2.2),
)

CONDITIONS: dict[str, WaterCondition] = {
    "clear": WaterCondition(
        name="clear",
        beta_D=(0.35, 0.10, 0.08),
        beta_B=(0.35, 0.10, 0.08),
        B_inf=(0.02, 0.20, 0.30),
        blur_px_per_m=0.0,
    ),
    "night": WaterCondition(
        name="night",
        beta_D=(0.35, 0.10, 0.08),
        beta_B=(0.35, 0.10, 0.08),
        B_inf=(0.004, 0.012, 0.016),
        ambient=0.0,
        sun=0.0,
        lamps=_NIGHT_LAMPS,
        exposure=1.0,
        blur_px_per_m=0.0,
    ),
    "slightly_turbid": WaterCondition(
        name="slightly_turbid",
        beta_D=(0.6, 0.45, 0.6),
        beta_B=(0.6, 0.45, 0.6),
        B_inf=(0.10, 0.35, 0.35),
        sun=0.35,
        ambient=0.6,
        exposure=1.15,
        blur_px_per_m=0.45,
    ),
    "very_turbid": WaterCondition(
        name="very_turbid",
        beta_D=(0.9, 0.9, 1.6),
        beta_B=(0.9, 0.9, 1.6),
        B_inf=(0.16, 0.40, 0.36),
        sun=0.2,
        ambient=0.65,
        exposure=1.3,
        blur_px_per_m=1.6,
    ),
}


def get_condition(name: str | WaterCondition) -> WaterCondition:
    """Look a condition up by name (or pass a WaterCondition through)."""
    if isinstance(name, WaterCondition):
        return name
    try:
        return CONDITIONS[name]
    except KeyError:
        raise ConfigError(
            f"unknown condition {name!r}; expected one of {', '.join(sorted(CONDITIONS))}"
        ) from None
