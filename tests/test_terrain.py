import numpy as np
import pytest

from backends import terrain as T
from backends.terrain import Terrain


def _tile_centre(t, ttype, level):
    k = t.types.index(ttype) * t.levels + level
    return t.tile_centres()[k]


def test_flat_and_centres():
    t = Terrain.make("flat", levels=2)
    assert t.is_flat and t.num_tiles == 2
    assert np.allclose(t.height_at(np.array([0.3, -5.0]), np.array([1.0, 2.0])), 0.0)
    pts, idx = t.spawn_points(5)
    assert np.allclose(pts[:, :2], t.tile_centres()[idx]) and list(idx) == [0, 1, 0, 1, 0]


def test_slope_formula():
    t = Terrain.make("mixed", levels=4)
    for level in range(4):
        d = (level + 1) / 4
        cx, cy = _tile_centre(t, "slope", level)
        dx = np.array([-1.5, -0.5, 0.0, 0.7, 1.9])
        h = t.height_at(cx + dx, np.full(5, cy + 0.3))
        assert np.allclose(h, np.tan(np.deg2rad(20 * d)) * dx, atol=1e-9)
    only = Terrain.make("slope", levels=4)
    assert np.rad2deg(np.arctan(np.max(np.abs(np.diff(only.heights, axis=0))) / only.resolution)) <= 20 + 1e-6


def test_steps_formula():
    t = Terrain.make("steps", levels=2)
    cx, cy = _tile_centre(t, "steps", 1)
    hs = 0.12
    assert np.isclose(t.height_at(cx, cy), 6 * hs)                   # top platform
    assert np.isclose(t.height_at(cx + 0.25 + 0.15, cy), 5 * hs)     # first step down
    assert np.isclose(t.height_at(cx, cy - (0.25 + 0.3 + 0.15)), 4 * hs)
    assert np.isclose(t.height_at(cx + 3.0, cy), 0.0)                # beyond the pyramid
    jumps = np.abs(np.diff(t.heights, axis=0))
    assert jumps.max() <= hs + 1e-9


def test_discrete_and_rough_bounds():
    t = Terrain.make("mixed", levels=4, seed=3)
    for ttype, bound in (("discrete", (0.0, 0.12)), ("rough", (-0.03, 0.03))):
        for level in range(4):
            d = (level + 1) / 4
            cx, cy = _tile_centre(t, ttype, level)
            xs, ys = np.meshgrid(np.linspace(cx - 3, cx + 3, 40), np.linspace(cy - 3, cy + 3, 40))
            h = t.height_at(xs, ys)
            assert h.min() >= bound[0] * d - 1e-9 and h.max() <= bound[1] * d + 1e-9
            assert h.std() > 0
    # discrete blocks are flat inside one 0.4 m block
    cx, cy = _tile_centre(t, "discrete", 3)
    bx = np.floor((cx - 1.0 - (cx - 4.0)) / 0.4) * 0.4 + (cx - 4.0)
    hh = t.height_at(np.array([bx + 0.05, bx + 0.2, bx + 0.34]), np.full(3, cy + 0.01 + np.floor(0.01 / 0.4)))
    assert np.ptp(hh) < 1e-9


def test_bilinear_exact_on_grid():
    t = Terrain.make("rough", levels=1, seed=1)
    i, j = np.array([10, 55, 120]), np.array([3, 77, 140])
    x, y = t.origin[0] + i * t.resolution, t.origin[1] + j * t.resolution
    assert np.allclose(t.height_at(x, y), t.heights[i, j])


def test_bad_terrain_name():
    with pytest.raises(ValueError, match="valid choices: flat, slope, steps, discrete, rough, mixed"):
        Terrain.make("lava")
    with pytest.raises(ValueError, match="out of range"):
        Terrain.make("flat", levels=0)
    assert T.TERRAIN_NAMES[-1] == "mixed"


def test_type_lists_build_those_columns_in_order():
    """`flat+slope` is the flat and slope columns of `mixed` (same formulas), in that order:
    half of the spawn tiles are slopes instead of a fifth."""
    t = Terrain.make("flat+slope", levels=2, seed=3)
    assert t.types == ("flat", "slope") and t.num_tiles == 4
    assert t.tile_types() == ("flat", "flat", "slope", "slope")
    ref = Terrain.make("slope", levels=2, seed=3)
    n_tile = int(round(t.tile_size / t.resolution))
    assert np.array_equal(t.heights[n_tile:], ref.heights)
    assert not np.any(t.heights[:n_tile])
    assert T.spawn_type_of("flat+slope") is None and T.spawn_type_of("slope") == "slope"
    for bad in ("flat+lava", "flat+flat", "", "flat+"):
        with pytest.raises(ValueError, match="joined by '\\+'"):
            Terrain.make(bad)


def test_per_level_keys_keep_types_apart_on_a_mix():
    from ftsr_bench.evaluate import level_keys
    slope = Terrain.make("slope")
    assert level_keys(slope, [0, 1, 2, 3, 0]).tolist() == ["1", "2", "3", "4", "1"]
    mix = Terrain.make("flat+slope")          # tiles 0-3 flat levels 1-4, 4-7 slope levels 1-4
    assert level_keys(mix, [1, 5, 7]).tolist() == ["flat/2", "slope/2", "slope/4"]
    # a mix evaluated on one of its types only reads as that type's levels
    assert level_keys(mix, [4, 6]).tolist() == ["1", "3"]
