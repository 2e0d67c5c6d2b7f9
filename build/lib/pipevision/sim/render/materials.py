"""Pipe colours and finishes of the synthetic renderer: albedo, gloss, faded paint, biofouling.

Albedos are linear RGB reflectances (the renderer applies display gamma at the sensor), chosen
for the paints and plastics pipes are made of: MARIS' yellow, safety orange, grey PVC (RAL 7011
about 0.3), white, black HDPE (carbon-black filled, about 0.04), and green, red and blue paints.

Gloss is a Blinn-Phong lobe normalised to conserve energy, ``(s + 8) / 8 (n.h)^s``, scaled by the
Fresnel reflectance of the surface (Schlick's approximation). In water the reflectance of a
plastic or a paint (n about 1.5) at normal incidence is ((1.5 - 1.333) / (1.5 + 1.333))^2 =
0.0035, ten times less than in air; the highlight is still bright where n.h is near 1.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeVar

from pipevision.errors import ConfigError

RGB = tuple[float, float, float]
T = TypeVar("T")

#: Named pipe albedos (linear RGB); "yellow" is the MARIS pipe, the renderer's default.
PIPE_COLOURS: dict[str, RGB] = {
    "yellow": (0.85, 0.62, 0.04),
    "orange": (0.80, 0.27, 0.03),
    "grey": (0.30, 0.31, 0.32),
    "white": (0.80, 0.80, 0.77),
    "black": (0.04, 0.04, 0.045),
    "green": (0.06, 0.34, 0.10),
    "red": (0.56, 0.04, 0.03),
    "blue": (0.03, 0.12, 0.50),
}

#: Fresnel reflectance at normal incidence of a plastic or paint (n = 1.5) in water (n = 1.333).
F0_PLASTIC_IN_WATER = ((1.5 - 1.333) / (1.5 + 1.333)) ** 2
FADE_RGB: RGB = (0.58, 0.58, 0.55)  # chalked (UV-oxidised) paint: paler, desaturated
FOULING_RGB: RGB = (0.13, 0.17, 0.08)  # algae and encrusting growth: dark olive


@dataclass(frozen=True)
class PipeMaterial:
    """The finish of a pipe's surface (its colour is `Pipe.rgb`); the defaults are matte paint."""

    specular: float = 0.0  # Fresnel reflectance at normal incidence, in water (0: matte)
    shininess: float = 300.0  # Blinn-Phong exponent of the highlight (larger: sharper)
    fade: float = 0.0  # 0-1: how far the paint has chalked toward FADE_RGB (in patches)
    fouling: float = 0.0  # 0-1: about the fraction of the surface grown over (FOULING_RGB)
    pattern_seed: int = 0  # seed of the fade and fouling patches

    def __post_init__(self) -> None:
        """Check the ranges (a reflectance or a fraction outside 0-1 is not a surface)."""
        for name in ("specular", "fade", "fouling"):
            x = getattr(self, name)
            if not 0.0 <= x <= 1.0:
                raise ConfigError(f"PipeMaterial.{name} must be in [0, 1], got {x}")
        if self.shininess < 1.0:
            raise ConfigError(f"PipeMaterial.shininess must be >= 1, got {self.shininess}")

    @property
    def plain(self) -> bool:
        """True for matte, untextured paint (the renderer's original pipe)."""
        return self.specular == 0.0 and self.fade == 0.0 and self.fouling == 0.0


#: Named finishes for `pipevision render --pipe-material` and the benchmarks.
PIPE_MATERIALS: dict[str, PipeMaterial] = {
    "matte": PipeMaterial(),
    "gloss": PipeMaterial(specular=F0_PLASTIC_IN_WATER, shininess=300.0),
    "faded": PipeMaterial(fade=0.6),
    "fouled": PipeMaterial(fouling=0.45),
}


def pipe_colour(name: str) -> RGB:
    """The albedo of a named pipe colour (a key of PIPE_COLOURS)."""
    return _lookup(PIPE_COLOURS, name, "pipe colour")


def pipe_material(name: str) -> PipeMaterial:
    """A named finish (a key of PIPE_MATERIALS)."""
    return _lookup(PIPE_MATERIALS, name, "pipe material")


def _lookup(table: dict[str, T], name: str, what: str) -> T:
    try:
        return table[name]
    except KeyError:
        raise ConfigError(f"unknown {what} {name!r}; expected one of {', '.join(table)}") from None
