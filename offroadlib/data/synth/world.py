"""The synthetic 3D world: a heightfield with a class per cell, raised vegetation and a road to follow.

Grid convention (same as the manifest's ``ground_truth_map``): ``grid[row, col]``, row index grows with
world y, column with world x; cell (r, c) covers ``origin + (c, r) * res`` to ``+ res``.

Each class has an elevation profile and a surface roughness, so LiDAR heights separate them:
paved road flat and smooth; hard earth slightly rough; soft earth / leaves and grass bumpier;
stones small blobs; mud low and smooth with flat puddles; bushes 0.6-1.8 m domes; trees 4-10 m crowns.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from .styles import CLASS_IDS as C
from .styles import Style
from .layout import cast_shadows, layout, smoothstep, surface_normals
from .textures import fractal_noise

__all__ = ["World", "build_world", "PROFILES"]

# class -> (mean elevation above bare ground in m, roughness std in m, roughness correlation in cells)
PROFILES: dict[str, tuple[float, float, float]] = {
    "paved_road": (0.00, 0.003, 1.0),
    "hard_earth": (0.01, 0.020, 1.0),
    "soft_earth": (0.04, 0.045, 1.0),
    "grass": (0.10, 0.050, 1.5),
    "stones": (0.08, 0.070, 1.5),
    "mud": (-0.04, 0.030, 2.0),
}


@dataclass
class World:
    """A rasterised two-layer world. Grids are ``(R, Cn)`` float32 metres unless said otherwise.

    A column is solid where ``z <= floor`` or ``bottom <= z <= height``: everywhere but under tree crowns
    ``bottom == floor``, so the column is solid up to ``height``; a crown floats from ``bottom`` to ``height``
    above the ground ``floor`` (its trunk cells are solid to the top).
    ``ground``: bare terrain; ``classes`` uint8: the top-down class (the ground-truth map);
    ``floor_classes`` uint8: the class of the floor under crowns; ``normals`` / ``floor_normals``
    (R, Cn, 3): unit normals of the top and floor surfaces; ``tone`` (R, Cn, 2): colour mixing fields;
    ``shade`` (R, Cn): 1 in sunlight, down to 0 in cast shadow; ``puddle`` bool: still water.
    """

    origin: np.ndarray            # (2,) world x, y of the corner of cell (0, 0)
    res: float
    height: np.ndarray
    floor: np.ndarray
    bottom: np.ndarray
    ground: np.ndarray
    classes: np.ndarray
    floor_classes: np.ndarray
    tone: np.ndarray
    normals: np.ndarray
    floor_normals: np.ndarray
    shade: np.ndarray
    puddle: np.ndarray
    centre_x: np.ndarray          # (L,) x samples of the road centreline
    centre_y: np.ndarray          # (L,) its y
    style: Style

    @property
    def shape(self) -> tuple[int, int]:
        return self.height.shape

    def cell(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nearest cell indices (row, col) of world points and an in-grid flag; all (N,)."""
        c = np.floor((x - self.origin[0]) / self.res).astype(np.int64)
        r = np.floor((y - self.origin[1]) / self.res).astype(np.int64)
        ok = (r >= 0) & (r < self.shape[0]) & (c >= 0) & (c < self.shape[1])
        return np.clip(r, 0, self.shape[0] - 1), np.clip(c, 0, self.shape[1] - 1), ok

    def surface(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """What a ray hitting world points ``p`` ``(N, 3)`` sees: class ``(N,)`` uint8, unit normal ``(N, 3)``
        (bilinear), on-floor flag ``(N,)``, cell row and column ``(N,)``."""
        r, c, _ = self.cell(p[:, 0], p[:, 1])
        on_floor = p[:, 2] <= self.floor[r, c] + 0.02
        cls = np.where(on_floor, self.floor_classes[r, c], self.classes[r, c])
        nrm = self._bilinear_vec(self.normals, p[:, 0], p[:, 1])
        gap = on_floor & (self.classes[r, c] == C["tree"])          # floor under a crown: its own normals
        if gap.any():
            nrm[gap] = self._bilinear_vec(self.floor_normals, p[gap, 0], p[gap, 1])
        under = ~on_floor & (p[:, 2] < 0.5 * (self.bottom[r, c] + self.height[r, c]))   # crown underside
        nrm[under] = nrm[under] * np.array([1, 1, -1], np.float32)
        bad = ~np.isfinite(nrm).all(1)
        nrm[bad] = (0, 0, 1)
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-6)
        return cls, nrm, on_floor, r, c

    def _bilinear_vec(self, g: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bilinear lookup of a vector grid ``(R, Cn, K)`` at world points -> ``(N, K)`` (clamped at borders)."""
        fx = (x - self.origin[0]) / self.res - 0.5
        fy = (y - self.origin[1]) / self.res - 0.5
        R, Cn = self.shape
        c0 = np.clip(np.floor(fx), 0, Cn - 2).astype(np.int64)
        r0 = np.clip(np.floor(fy), 0, R - 2).astype(np.int64)
        ax = np.clip(fx - c0, 0, 1).astype(np.float32)[:, None]
        ay = np.clip(fy - r0, 0, 1).astype(np.float32)[:, None]
        return ((g[r0, c0] * (1 - ax) + g[r0, c0 + 1] * ax) * (1 - ay)
                + (g[r0 + 1, c0] * (1 - ax) + g[r0 + 1, c0 + 1] * ax) * ay)

    def height_at(self, x: np.ndarray, y: np.ndarray, bilinear: bool = True, grid: np.ndarray | None = None
                  ) -> np.ndarray:
        """Height ``(N,)`` of the top surface (or of ``grid``) at world points; outside the grid: -inf."""
        g = self.height if grid is None else grid
        fx = (x - self.origin[0]) / self.res - 0.5
        fy = (y - self.origin[1]) / self.res - 0.5
        if not bilinear:
            r, c, ok = self.cell(x, y)
            return np.where(ok, g[r, c], -np.inf)
        c0 = np.floor(fx).astype(np.int64)
        r0 = np.floor(fy).astype(np.int64)
        ax = (fx - c0).astype(np.float32)
        ay = (fy - r0).astype(np.float32)
        R, Cn = self.shape
        ok = (r0 >= 0) & (r0 < R - 1) & (c0 >= 0) & (c0 < Cn - 1)
        r0 = np.clip(r0, 0, R - 2)
        c0 = np.clip(c0, 0, Cn - 2)
        h = ((g[r0, c0] * (1 - ax) + g[r0, c0 + 1] * ax) * (1 - ay)
             + (g[r0 + 1, c0] * (1 - ax) + g[r0 + 1, c0 + 1] * ax) * ay)
        return np.where(ok, h, -np.inf)

    def centreline(self, x: np.ndarray) -> np.ndarray:
        """Road centre y at world x, ``(N,)``."""
        return np.interp(x, self.centre_x, self.centre_y)


def build_world(style: Style, seed: int, length: float, res: float = 0.1, half_width: float = 40.0,
                margin: float = 80.0) -> World:
    """Build the world of one subset along a road of ``length`` metres starting at x = 0.

    The grid spans x in [-15, length + margin] and y in [-half_width, half_width].
    """
    rng = np.random.default_rng([seed, 7])
    x0, x1 = -15.0, length + margin
    nx, ny = int(round((x1 - x0) / res)), int(round(2 * half_width / res))
    origin = np.array([x0, -half_width])
    xs = x0 + (np.arange(nx) + 0.5) * res
    ys = -half_width + (np.arange(ny) + 0.5) * res
    # road centreline: two meanders
    ph = rng.uniform(0, 2 * np.pi, 2)
    cx = np.linspace(x0, x1, 2000)
    cy = (style.road_amplitude * np.sin(2 * np.pi * cx / style.road_wavelength + ph[0])
          + 0.25 * style.road_amplitude * np.sin(2 * np.pi * cx / (0.45 * style.road_wavelength) + ph[1]))
    cy -= np.interp(0.0, cx, cy)  # the drive starts at y = 0
    yc = np.interp(xs, cx, cy)
    slope = np.gradient(yc, xs)
    d = (ys[:, None] - yc[None, :]) / np.sqrt(1 + slope[None, :] ** 2)       # (ny, nx) lateral distance
    along_1d = ndimage.gaussian_filter1d(rng.standard_normal(nx), 12.0 / res)   # varies over ~30 m
    along_1d = (along_1d - along_1d.mean()) / (along_1d.std() + 1e-6)
    hw_1d = style.road_half_width + style.road_width_var * np.tanh(
        ndimage.gaussian_filter1d(rng.standard_normal(nx), 80) * 20)
    shape = (ny, nx)
    n = {k: fractal_noise(shape, rng, cell=cell, octaves=oct_) for k, cell, oct_ in
         (("a", 30, 3), ("b", 60, 4), ("c", 45, 4), ("e", 25, 3), ("f", 8, 2))}
    n["along"] = np.broadcast_to(along_1d[None, :], shape)
    hw = np.broadcast_to(hw_1d[None, :], shape)
    cls, tree_zone, bush_zone = layout(style, d, n["along"], hw, n, rng)

    # bare terrain: hills, flattened across the road
    hills = style.hills * fractal_noise(shape, rng, cell=250, octaves=3)
    road_level = np.interp(xs, xs, hills[np.clip(np.searchsorted(ys, yc), 0, ny - 1), np.arange(nx)])
    road_level = ndimage.gaussian_filter1d(road_level, 30)
    camber = 0.03 * np.tanh(ndimage.gaussian_filter1d(rng.standard_normal(nx), 60) * 15)
    flat_w = np.exp(-(d / (hw + 3.0)) ** 2)
    ground = (hills * (1 - flat_w) + (road_level[None, :] + camber[None, :] * d) * flat_w).astype(np.float32)

    # class elevation profiles and roughness
    top = ground.copy()
    names = {v: k for k, v in C.items()}
    for cid in np.unique(cls):
        name = names[int(cid)]
        if name not in PROFILES:
            continue
        mean, std, corr = PROFILES[name]
        sel = cls == cid
        rough = fractal_noise(shape, rng, cell=corr * 2, octaves=2) if corr > 1 else rng.standard_normal(shape)
        top[sel] += mean + std * rough[sel]
    puddle = (cls == C["mud"]) & (n["e"] > 1.2) if style.name != "A" else (cls == C["mud"]) & (n["f"] > 1.9)
    top[puddle] = (ground[puddle] - 0.06)

    # bushes: domes over the bush zone
    bush = bush_zone & (cls != C["paved_road"])
    inside = ndimage.distance_transform_edt(bush) * res
    bh = 1.2 + 0.4 * n["a"]
    bush_h = bh * smoothstep(0.0, 0.8, inside) + 0.12 * fractal_noise(shape, rng, cell=3, octaves=2)
    bush_h = np.maximum(bush_h, 0.25)
    cls[bush] = C["bush"]
    top[bush] = ground[bush] + bush_h[bush]
    floor = top.copy()
    floor_cls = cls.copy()
    bottom = top.copy()

    # trees: a trunk and a crown floating over the floor, at random positions inside the tree zone
    area = float(tree_zone.sum()) * res * res
    density = {"A": 0.03, "B": 0.008, "C": 0.07}[style.name]
    k = rng.poisson(area * density)
    zr, zc = np.nonzero(tree_zone)
    if k and zr.size:
        pick = rng.choice(zr.size, size=min(k, zr.size), replace=False)
        seeds = np.zeros(shape, bool)
        seeds[zr[pick], zc[pick]] = True
        m = int(seeds.sum())
        par = np.zeros((4,) + shape, np.float32)               # crown radius, tree height, crown base, trunk r
        par[:, seeds] = np.stack([rng.uniform(1.2, 3.0, m), rng.uniform(5.0, 11.0, m), rng.uniform(1.8, 3.2, m),
                                  rng.uniform(0.12, 0.3, m)])
        dist, (ir, ic) = ndimage.distance_transform_edt(~seeds, return_indices=True)
        dist = dist * res
        rad, th, base, trunk_r = par[:, ir, ic]
        wob = fractal_noise(shape, rng, cell=6, octaves=3)
        rad_eff = rad * (1 + 0.18 * wob)
        crown = dist < rad_eff
        trunk = dist < trunk_r
        q = np.sqrt(np.clip(1 - (dist / np.maximum(rad_eff, 1e-3)) ** 2, 0, 1))
        centre = base + 0.35 * (th - base)
        c_top = ground + centre + 0.65 * (th - base) * q + 0.25 * wob
        c_bot = ground + centre - 0.35 * (th - base) * q ** 0.7 + 0.2 * wob
        c_bot = np.maximum(c_bot, ground + base * 0.8)
        solid = crown & (c_top > c_bot + 0.05)
        top[solid] = np.maximum(c_top[solid], floor[solid])
        bottom[solid] = np.maximum(c_bot[solid], floor[solid])
        trunk &= solid
        bottom[trunk] = floor[trunk]
        cls[solid] = C["tree"]
        floor_cls[trunk] = C["tree"]
    puddle &= cls != C["tree"]

    # shading normals from a lightly smoothed surface (sub-cell roughness stays in the geometry, for LiDAR)
    normals = surface_normals(ndimage.gaussian_filter(top, 0.8), res)
    floor_normals = surface_normals(ndimage.gaussian_filter(floor, 0.8), res)
    shade = cast_shadows(top, floor, res, style)
    tone = np.stack([fractal_noise(shape, rng, cell=40, octaves=4), fractal_noise(shape, rng, cell=6, octaves=3)],
                    axis=-1)
    f32 = np.float32
    return World(origin=origin, res=res, height=top.astype(f32), floor=floor.astype(f32), bottom=bottom.astype(f32),
                 ground=ground, classes=cls, floor_classes=floor_cls, tone=tone.astype(f32), normals=normals,
                 floor_normals=floor_normals, shade=shade, puddle=puddle, centre_x=cx, centre_y=cy, style=style)
