"""`Terrain`, the elevation grid every stage reads, and the resampling of arrays onto grids."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from PIL import Image

from bipednav_cli.errors import RegistryError, TerrainError
from bipednav_cli.terrain import Terrain
from bipednav_cli.terrain.resample import box_resample, box_weights, linear_weights, resample
from terrain_helpers import one_line_error


# ----- Terrain ---------------------------------------------------------------------------------


def ramp_terrain(ny=3, nx=4, extent=(0.0, 3.0, 0.0, 2.0)) -> Terrain:
    # z = 10 * iy + ix on nodes x = 0..3, y = 0..2 (unit spacing)
    z = 10.0 * np.arange(ny)[:, None] + np.arange(nx)[None, :]
    return Terrain("ramp", z, extent)


def test_terrain_layout_and_defaults():
    t = Terrain("flat", np.zeros((50, 50)))
    assert t.extent_m == (-10.0, 10.0, -10.0, 10.0)
    assert t.default_start == (-5.0, -6.0, math.pi / 4)
    assert t.default_goal == (6.0, 6.0)
    assert t.shape == (50, 50)
    np.testing.assert_array_equal(t.x_m, np.linspace(-10, 10, 50))
    assert t.x_m[0] == -10.0 and t.x_m[-1] == 10.0
    assert t.cell_size_m == pytest.approx((20 / 49, 20 / 49))
    assert t.elevation_m.dtype == np.float64
    assert not t.elevation_m.flags.writeable


def test_terrain_copies_its_array():
    z = np.zeros((3, 3))
    t = Terrain("t", z)
    z[0, 0] = 5.0
    assert t.elevation_m[0, 0] == 0.0


@pytest.mark.parametrize(
    "elevation, extent",
    [
        (np.zeros(5), (0, 1, 0, 1)),
        (np.zeros((1, 5)), (0, 1, 0, 1)),
        (np.zeros((2, 2, 2)), (0, 1, 0, 1)),
        (np.array([[0.0, np.nan], [0.0, 0.0]]), (0, 1, 0, 1)),
        (np.array([[0.0, np.inf], [0.0, 0.0]]), (0, 1, 0, 1)),
        (np.zeros((2, 2)), (1, 0, 0, 1)),
        (np.zeros((2, 2)), (0, 1, 1, 1)),
        (np.zeros((2, 2)), (0, 1, 0)),
    ],
)
def test_terrain_rejects_bad_grids(elevation, extent):
    with pytest.raises(TerrainError) as excinfo:
        Terrain("bad", elevation, extent)
    one_line_error(excinfo, "'bad'")


def test_grid_points_order_is_row_major_south_first():
    t = ramp_terrain()
    points, heights = t.grid_points(), t.grid_heights()
    ny, nx = t.shape
    assert points.shape == (ny * nx, 2) and heights.shape == (ny * nx,)
    for iy in range(ny):
        for ix in range(nx):
            k = iy * nx + ix
            assert tuple(points[k]) == (t.x_m[ix], t.y_m[iy])
            assert heights[k] == t.elevation_m[iy, ix] == 10 * iy + ix
    np.testing.assert_array_equal(t.height(points), heights)
    np.testing.assert_array_equal(t.height(points, method="nearest"), heights)


def test_bilinear_at_nodes_and_midpoints():
    z = np.array([[0.0, 1.0, 5.0], [2.0, 4.0, 9.0]])
    t = Terrain("t", z, (0.0, 2.0, 0.0, 1.0))
    assert t.height([0.0, 0.0]) == 0.0
    assert t.height([2.0, 1.0]) == 9.0
    assert t.height([0.5, 0.0]) == pytest.approx(0.5)  # midpoint of the south edge
    assert t.height([0.0, 0.5]) == pytest.approx(1.0)  # midpoint of the west edge
    assert t.height([0.5, 0.5]) == pytest.approx((0 + 1 + 2 + 4) / 4)  # cell centre
    assert t.height([1.5, 0.5]) == pytest.approx((1 + 5 + 4 + 9) / 4)
    assert t.height([1.25, 0.75]) == pytest.approx(
        0.75 * 0.25 * 1 + 0.25 * 0.25 * 5 + 0.75 * 0.75 * 4 + 0.25 * 0.75 * 9
    )


def test_bilinear_reproduces_a_plane_and_is_vectorised():
    x = np.linspace(-10, 10, 21)
    y = np.linspace(-10, 10, 11)
    xx, yy = np.meshgrid(x, y)
    t = Terrain("plane", 0.3 * xx - 0.2 * yy + 1.0)
    pts = np.random.default_rng(0).uniform(-10, 10, size=(3, 4, 2))
    got = t.height(pts)
    assert got.shape == (3, 4)
    np.testing.assert_allclose(got, 0.3 * pts[..., 0] - 0.2 * pts[..., 1] + 1.0, atol=1e-12)


def test_nearest_lookup():
    t = ramp_terrain()
    assert t.height([1.2, 0.7], method="nearest") == 11.0
    assert t.height([1.6, 0.2], method="nearest") == 2.0
    assert t.height([0.5, 0.5], method="nearest") == 11.0  # ties go north-east
    assert t.height([2.9, 1.9], method="nearest") == 23.0


def test_points_outside_are_clamped():
    t = ramp_terrain()
    assert t.height([-5.0, -5.0]) == 0.0
    assert t.height([99.0, 1.0]) == 13.0
    assert t.height([1.0, 99.0], method="nearest") == 21.0
    np.testing.assert_array_equal(
        t.contains(np.array([[0, 0], [3, 2], [-0.1, 1], [1, 2.1]])), [True, True, False, False]
    )



@pytest.mark.parametrize("method", ["bilinear", "nearest"])
def test_a_point_with_a_nan_coordinate_has_no_height(method):
    t = Terrain("t", np.arange(63.0).reshape(7, 9), (-2.0, 3.0, -1.0, 4.0))
    pts = np.array([[0.5, 1.0], [np.nan, 1.0], [0.5, np.inf], [-np.inf, np.nan]])
    z = t.height(pts, method=method)
    assert z[0] == t.height(pts[:1], method=method)[0] and np.isfinite(z[0])
    assert np.isnan(z[1]) and np.isnan(z[3])
    assert z[2] == t.height(np.array([[0.5, 4.0]]), method=method)[0]  # clamped to the edge, as any outside


def test_height_at_equals_the_vectorised_lookup():
    z = np.random.default_rng(1).normal(size=(7, 9))
    t = Terrain("t", z, (-2.0, 3.0, -1.0, 4.0))
    rng = np.random.default_rng(2)
    pts = np.vstack([rng.uniform(-3.0, 4.0, size=(2000, 2)), t.grid_points(),
                     [[-2.0, -1.0], [3.0, 4.0], [3.0, -1.0], [-2.0, 4.0]]])
    heights = t.height(pts)
    inside = t.contains(pts)
    for (x, y), h, c in zip(pts.tolist(), heights, inside):
        assert t.height_at(x, y) == h  # bit for bit, not approximately
        assert t.point_height(x, y) == h
        assert t.contains_at(x, y) == c
    # the bound lookup function stays behind when the terrain is pickled (for a worker), and
    # the copy builds its own
    copy = pickle.loads(pickle.dumps(t))
    assert "point_height" not in copy.__dict__
    assert copy.height_at(0.3, 1.7) == t.height_at(0.3, 1.7)

def test_unknown_lookup_lists_the_valid_ones():
    with pytest.raises(RegistryError, match="bilinear, nearest"):
        ramp_terrain().height([0, 0], method="cubic")


def test_untraversable_is_strictly_above_z_safe():
    t = Terrain("t", np.array([[0.0, 0.15], [0.1500001, 0.5]]))
    np.testing.assert_array_equal(t.untraversable(), [[False, False], [True, True]])
    assert t.untraversable_fraction() == 0.5
    assert t.untraversable_fraction(z_safe=0.6) == 0.0


# ----- resampling ------------------------------------------------------------------------------


def test_box_weights_are_area_overlaps():
    w = box_weights(3, 2)  # output cells [0, 1.5) and [1.5, 3)
    np.testing.assert_allclose(w, [[2 / 3, 1 / 3, 0], [0, 1 / 3, 2 / 3]])
    np.testing.assert_allclose(box_weights(1201, 50).sum(axis=1), 1.0)


def area_average_by_repeat(a: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Independent area average: split every sample into ny_out x nx_out equal parts, then
    average ny_in x nx_in consecutive parts per output cell."""
    (ny, nx), (my, mx) = a.shape, shape
    fine = np.repeat(np.repeat(a, my, axis=0), mx, axis=1)
    return fine.reshape(my, ny, mx, nx).mean(axis=(1, 3))


def test_box_resample_is_an_area_average():
    a = np.random.default_rng(1).uniform(0, 100, size=(13, 17))
    np.testing.assert_allclose(box_resample(a, (4, 5)), area_average_by_repeat(a, (4, 5)))


def test_box_resample_matches_pillow_box_for_whole_ratios():
    a = np.random.default_rng(1).uniform(0, 100, size=(12, 15)).astype(np.float32)
    ref = np.asarray(Image.fromarray(a, mode="F").resize((5, 4), Image.Resampling.BOX))
    np.testing.assert_allclose(box_resample(a, (4, 5)), ref, rtol=1e-5)


def test_linear_weights_keep_the_ends():
    np.testing.assert_allclose(linear_weights(2, 3), [[1, 0], [0.5, 0.5], [0, 1]])
    a = np.array([[0.0, 2.0], [4.0, 6.0]])
    np.testing.assert_allclose(resample(a, (3, 3)), [[0, 1, 2], [2, 3, 4], [4, 5, 6]])
