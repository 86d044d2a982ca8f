"""One heightfield made of tiles: the terrains of the paper, shared by both simulators.

Tiles are `tile_size` metres square and laid out as a grid: one column per terrain type,
one row per difficulty level (difficulty d = (row + 1) / levels). Heights are in metres on
a regular grid of `resolution` metres; the same array is compiled into MuJoCo's hfield and
PyBullet's heightfield, and `height_at` reads it for observations, so both backends see the
same height map.

| type       | surface (d = difficulty in (0, 1])                                       |
|------------|--------------------------------------------------------------------------|
| `flat`     | z = 0                                                                    |
| `slope`    | plane of inclination 20 deg * d along x through the tile centre for      |
|            | |x - cx| <= L/4, folded back to 0 at the tile edges (triangle wave)      |
| `steps`    | pyramid of 6 steps, height 0.12 m * d each, 0.30 m deep, 0.5 m top       |
| `discrete` | 0.4 m square blocks of height U(0, 0.12 m * d)                           |
| `rough`    | uniform noise U(-0.03 m * d, 0.03 m * d) on a 0.1 m grid, interpolated   |

`mixed` is all five types; a `+`-joined list of distinct types (e.g. `flat+slope`) is those
columns in that order (a training mix that weights some types more than `mixed` does).
Environments spawn at tile centres, env i on tile i mod num_tiles.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TERRAIN_TYPES = ("flat", "slope", "steps", "discrete", "rough")
TERRAIN_NAMES = TERRAIN_TYPES + ("mixed",)

MAX_SLOPE_DEG = 20.0
MAX_STEP_HEIGHT = 0.12
STEP_DEPTH = 0.30
STEP_COUNT = 6
STEP_TOP = 0.5
BLOCK_SIZE = 0.4
MAX_BLOCK_HEIGHT = 0.12
MAX_ROUGHNESS = 0.03
ROUGH_CELL = 0.1


def terrain_types(name: str) -> tuple[str, ...]:
    """The tile types of a terrain name: `mixed` -> all five, `flat+slope` -> (flat, slope)."""
    if name == "mixed":
        return TERRAIN_TYPES
    parts = tuple(name.split("+")) if isinstance(name, str) else ()
    if not parts or any(p not in TERRAIN_TYPES for p in parts) or len(set(parts)) != len(parts):
        raise ValueError(f"unknown terrain {name!r}; valid choices: {', '.join(TERRAIN_NAMES)}, "
                         f"or distinct types joined by '+' (e.g. flat+slope)")
    return parts


def spawn_type_of(name: str) -> str | None:
    """The tile type evaluation spawns on: the type itself for a one-type terrain, else None (all)."""
    types = terrain_types(name)
    return types[0] if len(types) == 1 else None


@dataclass
class Terrain:
    """A tiled heightfield. Build with `Terrain.make(name, ...)`."""
    name: str
    types: tuple[str, ...]
    levels: int
    tile_size: float
    resolution: float
    heights: np.ndarray          # (nx, ny) metres, heights[i, j] at (origin + (i, j) * res)
    origin: np.ndarray           # (2,) world x, y of heights[0, 0]
    seed: int

    @classmethod
    def make(cls, name: str = "flat", levels: int = 4, tile_size: float = 8.0,
             resolution: float = 0.05, seed: int = 0) -> "Terrain":
        types = terrain_types(name)   # validates the name first
        if not 1 <= levels <= 10:
            raise ValueError(f"terrain levels {levels} out of range; valid: 1..10")
        if not 2.0 <= tile_size <= 40.0:
            raise ValueError(f"tile_size {tile_size} out of range; valid: 2..40 m")
        if not 0.01 <= resolution <= 0.2:
            raise ValueError(f"resolution {resolution} out of range; valid: 0.01..0.2 m")
        n_tile = int(round(tile_size / resolution))
        nx, ny = n_tile * len(types) + 1, n_tile * levels + 1
        heights = np.zeros((nx, ny))
        rng = np.random.default_rng(seed)
        # Tiles are centred on the world origin as a whole.
        origin = -0.5 * np.array([(nx - 1) * resolution, (ny - 1) * resolution])
        for col, ttype in enumerate(types):
            for row in range(levels):
                d = (row + 1) / levels
                sl = (slice(col * n_tile, (col + 1) * n_tile + 1), slice(row * n_tile, (row + 1) * n_tile + 1))
                u = (np.arange(n_tile + 1) * resolution - tile_size / 2)
                ux, uy = np.meshgrid(u, u, indexing="ij")   # coordinates relative to tile centre
                heights[sl] = tile_heights(ttype, d, ux, uy, tile_size, rng)
        return cls(name, types, levels, tile_size, resolution, heights, origin, seed)

    # -- geometry -----------------------------------------------------------------------
    @property
    def num_tiles(self) -> int:
        return len(self.types) * self.levels

    @property
    def size(self) -> np.ndarray:
        """World extent (x, y) in metres."""
        return (np.array(self.heights.shape) - 1) * self.resolution

    def tile_centres(self) -> np.ndarray:
        """(num_tiles, 2) world x, y of every tile centre, type-major (tile k: type k // levels)."""
        cols, rows = np.meshgrid(np.arange(len(self.types)), np.arange(self.levels), indexing="ij")
        xy = (np.stack([cols.ravel(), rows.ravel()], -1) + 0.5) * self.tile_size
        return xy + self.origin

    def tile_types(self) -> tuple[str, ...]:
        return tuple(t for t in self.types for _ in range(self.levels))

    def tile_levels(self, tiles) -> np.ndarray:
        """The difficulty row of each tile index, 1 = easiest (difficulty d = row / levels)."""
        return np.asarray(tiles, dtype=np.int64) % self.levels + 1

    def spawn_points(self, num_envs: int, only_type: str | None = None,
                     block: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Env i spawns at the centre of tile (i // block) mod num_tiles (of `only_type` if
        given): `block` consecutive envs share a tile (evaluation: the four poses cycle over the
        env index, so block = 4 puts every pose on every tile instead of pose k on tiles k, k + 4...).
        Returns (num_envs, 3) positions (z = ground height) and (num_envs,) tile indices."""
        if not isinstance(block, int) or block < 1:
            raise ValueError(f"spawn block {block!r} out of range; valid: an integer >= 1")
        tiles = np.arange(self.num_tiles)
        if only_type is not None:
            if only_type not in self.types:
                raise ValueError(f"terrain type {only_type!r} not in this terrain; valid choices: {', '.join(self.types)}")
            tiles = tiles[np.array(self.tile_types()) == only_type]
        idx = tiles[(np.arange(num_envs) // block) % len(tiles)]
        xy = self.tile_centres()[idx]
        z = self.height_at(xy[:, 0], xy[:, 1])
        return np.concatenate([xy, z[:, None]], 1), idx

    def height_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bilinear height (m) at world (x, y), any matching shapes; clamped at the edges."""
        x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        if self.is_flat:
            return np.zeros(np.broadcast_shapes(x.shape, y.shape))
        nx, ny = self.heights.shape
        inv = 1.0 / self.resolution
        fx = np.clip((x - self.origin[0]) * inv, 0, nx - 1.000001)
        fy = np.clip((y - self.origin[1]) * inv, 0, ny - 1.000001)
        ix, iy = fx.astype(np.int64), fy.astype(np.int64)
        tx, ty = fx - ix, fy - iy
        flat = self._flat_heights
        k = ix * ny + iy                      # gathers on the raveled array
        h00, h01 = flat[k], flat[k + 1]
        h10, h11 = flat[k + ny], flat[k + ny + 1]
        return (h00 + tx * (h10 - h00)) * (1 - ty) + (h01 + tx * (h11 - h01)) * ty

    @property
    def _flat_heights(self) -> np.ndarray:
        cached = self.__dict__.get("_raveled")
        if cached is None or cached.size != self.heights.size:
            cached = self.__dict__["_raveled"] = np.ascontiguousarray(self.heights).ravel()
        return cached

    @property
    def is_flat(self) -> bool:
        cached = self.__dict__.get("_is_flat")
        if cached is None:
            cached = self.__dict__["_is_flat"] = not np.any(self.heights)
        return cached


def tile_heights(ttype: str, d: float, ux: np.ndarray, uy: np.ndarray, tile_size: float,
                 rng: np.random.Generator) -> np.ndarray:
    """Heights of one tile of type `ttype` at difficulty d on local coordinates (ux, uy)."""
    L = tile_size
    if ttype == "flat":
        return np.zeros_like(ux)
    if ttype == "slope":
        q = L / 4
        tri = np.where(ux > q, L / 2 - ux, np.where(ux < -q, -L / 2 - ux, ux))
        return np.tan(np.deg2rad(MAX_SLOPE_DEG * d)) * tri
    if ttype == "steps":
        r = np.maximum(np.abs(ux), np.abs(uy)) - STEP_TOP / 2
        k = np.ceil(np.maximum(r, 0.0) / STEP_DEPTH)   # steps down from the top platform
        return MAX_STEP_HEIGHT * d * np.clip(STEP_COUNT - k, 0, STEP_COUNT)
    if ttype == "discrete":
        nb = int(np.ceil(L / BLOCK_SIZE))
        blocks = rng.uniform(0.0, MAX_BLOCK_HEIGHT * d, size=(nb + 1, nb + 1))
        bi = np.clip(((ux + L / 2) / BLOCK_SIZE).astype(int), 0, nb)
        bj = np.clip(((uy + L / 2) / BLOCK_SIZE).astype(int), 0, nb)
        h = blocks[bi, bj]
        edge = (np.abs(ux) > L / 2 - BLOCK_SIZE) | (np.abs(uy) > L / 2 - BLOCK_SIZE)
        return np.where(edge, 0.0, h)
    if ttype == "rough":
        nc = int(np.ceil(L / ROUGH_CELL))
        coarse = rng.uniform(-MAX_ROUGHNESS * d, MAX_ROUGHNESS * d, size=(nc + 1, nc + 1))
        fx = np.clip((ux + L / 2) / ROUGH_CELL, 0, nc - 1e-6)
        fy = np.clip((uy + L / 2) / ROUGH_CELL, 0, nc - 1e-6)
        ix, iy = fx.astype(int), fy.astype(int)
        tx, ty = fx - ix, fy - iy
        return ((1 - tx) * (1 - ty) * coarse[ix, iy] + tx * (1 - ty) * coarse[ix + 1, iy]
                + (1 - tx) * ty * coarse[ix, iy + 1] + tx * ty * coarse[ix + 1, iy + 1])
    raise ValueError(f"unknown terrain type {ttype!r}; valid choices: {', '.join(TERRAIN_TYPES)}")
