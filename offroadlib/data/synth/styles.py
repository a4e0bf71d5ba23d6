"""Class table and per-subset styles (palette, light, road geometry) of the synthetic world.

Subsets differ the way the paper's do: A narrow roads with bushes aside; B wide, open scenes; C woodland
paths (wet, slimy, leaf-covered) and flatland without road structure. Each has its own palette, sun, sky,
haze and camera response, so that train-on-A test-on-C is a real domain shift. Two classes may share a
colour (C's hard and soft earth): texture and geometry still tell them apart.
"""
from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["CLASSES", "CLASS_IDS", "SKY_ID", "Style", "STYLES", "get_style"]

# id, name, display colour (for masks and figures only, never for rendering)
CLASSES: tuple[tuple[int, str, tuple[int, int, int]], ...] = (
    (0, "paved_road", (128, 128, 128)),
    (1, "hard_earth", (196, 150, 90)),
    (2, "soft_earth", (120, 72, 30)),
    (3, "grass", (100, 210, 60)),
    (4, "bush", (20, 120, 40)),
    (5, "tree", (0, 70, 0)),
    (6, "stones", (220, 220, 150)),
    (7, "mud", (70, 50, 160)),
    (255, "sky", (150, 200, 250)),
)
CLASS_IDS: dict[str, int] = {name: cid for cid, name, _ in CLASSES}
SKY_ID = 255

RGB = tuple[float, float, float]


@dataclass(frozen=True)
class Style:
    """Everything that makes one subset look like itself.

    ``tints[name] = (rgb_a, rgb_b)``: linear-light albedo pair mixed by a world noise field;
    ``contrast[name]``: texture amplitude; ``texel[name]``: metres per level-0 texel.
    """

    name: str
    road_half_width: float          # metres, mean
    road_width_var: float           # metres, amplitude of width changes along the road
    road_amplitude: float           # metres, lateral meander of the centreline
    road_wavelength: float          # metres
    hills: float                    # metres, amplitude of low-frequency terrain
    sun_elevation: float            # degrees
    sun_azimuth: float              # degrees (world frame, from +x towards +y)
    sun_rgb: RGB
    ambient: float
    sky_horizon: RGB
    sky_zenith: RGB
    clouds: float                   # 0..1 cloud cover
    haze: float                     # metres, e-folding distance of aerial perspective
    exposure: float
    noise_sigma: float              # camera read noise, DN (0..255)
    saturation: float
    tints: dict[str, tuple[RGB, RGB]] = field(default_factory=dict)
    contrast: dict[str, float] = field(default_factory=dict)


_TEXEL = {"paved_road": 0.006, "hard_earth": 0.012, "soft_earth": 0.006, "grass": 0.004, "bush": 0.008,
          "tree": 0.012, "bark": 0.01, "stones": 0.004, "mud": 0.015}
TEXEL = _TEXEL

_CONTRAST = {"paved_road": 0.10, "hard_earth": 0.22, "soft_earth": 0.35, "grass": 0.45, "bush": 0.45,
             "tree": 0.45, "bark": 0.35, "stones": 0.40, "mud": 0.12}

STYLES: dict[str, Style] = {
    "A": Style(
        name="A", road_half_width=1.7, road_width_var=0.3, road_amplitude=3.0, road_wavelength=80.0, hills=1.2,
        sun_elevation=50.0, sun_azimuth=30.0, sun_rgb=(1.0, 0.97, 0.9), ambient=0.45,
        sky_horizon=(0.80, 0.85, 0.90), sky_zenith=(0.35, 0.55, 0.85), clouds=0.35, haze=140.0,
        exposure=1.0, noise_sigma=2.0, saturation=1.0,
        tints={
            "paved_road": ((0.30, 0.30, 0.31), (0.36, 0.35, 0.34)),
            "hard_earth": ((0.38, 0.31, 0.22), (0.44, 0.36, 0.26)),
            "soft_earth": ((0.36, 0.26, 0.16), (0.46, 0.38, 0.25)),
            "grass": ((0.20, 0.30, 0.10), (0.38, 0.36, 0.18)),
            "bush": ((0.09, 0.19, 0.06), (0.14, 0.22, 0.07)),
            "tree": ((0.07, 0.18, 0.06), (0.12, 0.22, 0.07)),
            "bark": ((0.18, 0.14, 0.10), (0.24, 0.18, 0.12)),
            "stones": ((0.48, 0.47, 0.45), (0.40, 0.38, 0.34)),
            "mud": ((0.22, 0.17, 0.11), (0.26, 0.20, 0.13)),
        },
        contrast=dict(_CONTRAST),
    ),
    "B": Style(
        name="B", road_half_width=4.5, road_width_var=0.8, road_amplitude=3.0, road_wavelength=140.0, hills=2.5,
        sun_elevation=30.0, sun_azimuth=-60.0, sun_rgb=(1.0, 0.92, 0.80), ambient=0.40,
        sky_horizon=(0.80, 0.82, 0.84), sky_zenith=(0.30, 0.50, 0.85), clouds=0.15, haze=220.0,
        exposure=0.95, noise_sigma=1.5, saturation=0.95,
        tints={
            "paved_road": ((0.38, 0.37, 0.36), (0.44, 0.43, 0.41)),
            "hard_earth": ((0.46, 0.38, 0.27), (0.52, 0.43, 0.31)),
            "soft_earth": ((0.40, 0.30, 0.20), (0.50, 0.42, 0.28)),
            "grass": ((0.44, 0.42, 0.22), (0.30, 0.40, 0.14)),
            "bush": ((0.20, 0.30, 0.10), (0.26, 0.32, 0.12)),
            "tree": ((0.12, 0.24, 0.08), (0.16, 0.26, 0.10)),
            "bark": ((0.22, 0.17, 0.12), (0.28, 0.22, 0.15)),
            "stones": ((0.58, 0.56, 0.52), (0.50, 0.46, 0.40)),
            "mud": ((0.30, 0.24, 0.16), (0.34, 0.27, 0.18)),
        },
        contrast=dict(_CONTRAST),
    ),
    "C": Style(
        name="C", road_half_width=1.1, road_width_var=0.3, road_amplitude=4.0, road_wavelength=60.0, hills=0.8,
        sun_elevation=22.0, sun_azimuth=120.0, sun_rgb=(0.85, 0.88, 0.95), ambient=0.60,
        sky_horizon=(0.72, 0.74, 0.76), sky_zenith=(0.55, 0.60, 0.68), clouds=0.8, haze=120.0,
        exposure=0.85, noise_sigma=3.5, saturation=0.8,
        tints={
            "paved_road": ((0.26, 0.26, 0.27), (0.30, 0.30, 0.30)),
            "hard_earth": ((0.30, 0.24, 0.17), (0.34, 0.27, 0.19)),
            "soft_earth": ((0.34, 0.20, 0.09), (0.26, 0.24, 0.12)),   # fallen leaves
            "grass": ((0.18, 0.30, 0.12), (0.27, 0.27, 0.13)),
            "bush": ((0.09, 0.20, 0.08), (0.14, 0.24, 0.09)),
            "tree": ((0.06, 0.14, 0.06), (0.10, 0.18, 0.07)),
            "bark": ((0.14, 0.11, 0.09), (0.18, 0.14, 0.10)),
            "stones": ((0.32, 0.33, 0.30), (0.20, 0.24, 0.16)),       # mossy wood and stones
            "mud": ((0.17, 0.13, 0.09), (0.20, 0.16, 0.11)),
        },
        contrast=dict(_CONTRAST, hard_earth=0.3, mud=0.15),
    ),
}


def get_style(subset: str) -> Style:
    """The :class:`Style` of subset ``'A' | 'B' | 'C'`` (raises ``OffroadError`` otherwise)."""
    from ...errors import fail

    if subset not in STYLES:
        raise fail(f"unknown synthetic subset '{subset}' (choose from {', '.join(STYLES)})")
    return STYLES[subset]
