"""Terrain grids, file loaders, the synthetic terrains and the named-terrain registry."""

from __future__ import annotations

import gzip
import io
import math
import os
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from scipy.ndimage import label

from bipednav_cli.errors import BipednavError, RegistryError, TerrainError
from bipednav_cli.terrain import (
    DEFAULT_TERRAIN,
    EMBEDDED_TERRAINS,
    RESCALE_OPTION,
    Terrain,
    available,
    load_named,
    load_terrain,
    units_warning,
)
from bipednav_cli.terrain import registry, synthetic
from bipednav_cli.terrain.loaders import min_max, terrain_stem
from bipednav_cli.terrain.resample import box_resample, box_weights, linear_weights, resample

PAPER_TERRAINS = ("N17E102", "N24W102", "N37W112")


def one_line_error(excinfo, *needles: str) -> str:
    message = str(excinfo.value)
    assert "\n" not in message
    for needle in needles:
        assert needle in message
    return message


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
        assert t.contains_at(x, y) == c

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


# ----- images ----------------------------------------------------------------------------------


def save_image(path: Path, array: np.ndarray, mode: str | None = None) -> Path:
    Image.fromarray(array, mode=mode).save(path) if mode else Image.fromarray(array).save(path)
    return path


def hand_image() -> np.ndarray:
    """4x4 RGB, 2x2 blocks. North-west: pure red, north-east: grey rows 100 and 50,
    south-west: pure green, south-east: pure blue."""
    img = np.zeros((4, 4, 3), dtype=np.uint8)
    img[0:2, 0:2] = (255, 0, 0)
    img[0, 2:4] = (100, 100, 100)
    img[1, 2:4] = (50, 50, 50)
    img[2:4, 0:2] = (0, 255, 0)
    img[2:4, 2:4] = (0, 0, 255)
    return img


# Luma, ITU-R 601 as Pillow rounds it: red 0.299*255 = 76.2 -> 76, green 0.587*255 = 149.7 -> 150,
# blue 0.114*255 = 29.1 -> 29, grey block mean (100+50)/2 = 75. Flipped (south first):
# row 0 = [green 150, blue 29], row 1 = [red 76, grey 75]; min 29, max 150, range 121.
HAND_EXPECTED_M = 0.5 * np.array([[121, 0], [47, 46]]) / 121


def test_image_preprocessing_hand_computed(tmp_path):
    path = save_image(tmp_path / "hand.png", hand_image())
    t = load_terrain(path, grid=(2, 2), extent_m=(0, 1, 0, 1))
    np.testing.assert_allclose(t.elevation_m, HAND_EXPECTED_M, atol=1e-15)
    assert t.name == "hand" and t.source == str(path)
    assert t.elevation_m.min() == 0.0 and t.elevation_m.max() == 0.5


def test_image_elevation_range_and_grid_order(tmp_path):
    path = save_image(tmp_path / "hand.bmp", hand_image())
    t = load_terrain(path, grid=(2, 2), elevation_range_m=(1.0, 2.0))
    np.testing.assert_allclose(t.elevation_m, 1.0 + 2 * HAND_EXPECTED_M)
    wide = np.tile(np.arange(12, dtype=np.uint8)[None, :] * 20, (6, 1))
    t = load_terrain(save_image(tmp_path / "wide.png", wide), grid=(3, 4))
    assert t.shape == (3, 4)  # grid is (ny, nx)
    assert np.all(np.diff(t.elevation_m[0]) > 0)  # brighter to the east stays east


def test_opaque_rgba_equals_rgb(tmp_path):
    rgb = np.random.default_rng(2).integers(0, 256, size=(30, 30, 3), dtype=np.uint8)
    rgba = np.dstack([rgb, np.full((30, 30), 255, np.uint8)])
    a = load_terrain(save_image(tmp_path / "a.png", rgb), grid=(5, 5))
    b = load_terrain(save_image(tmp_path / "b.png", rgba, "RGBA"), grid=(5, 5))
    np.testing.assert_array_equal(a.elevation_m, b.elevation_m)


def test_rgba_is_averaged_alpha_weighted_and_alpha_dropped(tmp_path):
    # a block of two grey-200 opaque pixels and two transparent black ones averages to ~200
    # (Pillow resizes RGBA premultiplied), not 100; convert("L") then ignores alpha.
    img = np.zeros((4, 4, 4), dtype=np.uint8)
    img[..., 3] = 255
    img[0:2, 0:2] = (200, 200, 200, 255)
    img[0, 0:2] = (0, 0, 0, 0)
    img[2:4, 2:4] = (255, 255, 255, 255)  # so that z = L with the range (0, 255)
    t = load_terrain(
        save_image(tmp_path / "rgba.png", img, "RGBA"), grid=(2, 2), elevation_range_m=(0.0, 255.0)
    )
    north_west = t.elevation_m[1, 0]
    assert north_west == pytest.approx(200.0, abs=2.0)


def test_palette_image_is_box_averaged(tmp_path):
    grey = np.zeros((4, 4), dtype=np.uint8)
    grey[:, 0] = 200  # each 2x2 block in the western column averages to 100
    rgb = np.dstack([grey] * 3)
    Image.fromarray(rgb).convert("P").save(tmp_path / "p.png")
    Image.fromarray(rgb).save(tmp_path / "rgb.png")
    p = load_terrain(tmp_path / "p.png", grid=(2, 2), elevation_range_m=(0, 100))
    ref = load_terrain(tmp_path / "rgb.png", grid=(2, 2), elevation_range_m=(0, 100))
    np.testing.assert_allclose(p.elevation_m, ref.elevation_m, atol=1.0)


def test_sixteen_bit_image_is_not_clipped(tmp_path):
    img = np.zeros((4, 4), dtype=np.uint16)
    img[0:2, 0:2], img[0:2, 2:4], img[2:4, 0:2], img[2:4, 2:4] = 300, 600, 1000, 0
    path = tmp_path / "dem16.png"
    Image.fromarray(img).save(path)
    t = load_terrain(path, grid=(2, 2))
    np.testing.assert_allclose(t.elevation_m, [[0.5, 0.0], [0.15, 0.3]])


def test_constant_image_maps_to_zero(tmp_path):
    path = save_image(tmp_path / "flat.jpg", np.full((8, 8, 3), 77, np.uint8))
    t = load_terrain(path, grid=(4, 4))
    np.testing.assert_array_equal(t.elevation_m, np.zeros((4, 4)))


def test_min_max_formula():
    np.testing.assert_allclose(min_max(np.array([2.0, 4.0, 6.0]), (1.0, 3.0)), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(min_max(np.array([5.0, 5.0]), (0.25, 1.0)), [0.25, 0.25])


@pytest.mark.parametrize("content", [b"", b"not an image at all", b"\x89PNG\r\n\x1a\nbroken"])
def test_corrupt_image_is_a_terrain_error(tmp_path, content):
    path = tmp_path / "bad.png"
    path.write_bytes(content)
    with pytest.raises(TerrainError) as excinfo:
        load_terrain(path)
    one_line_error(excinfo, str(path))


def test_truncated_png_is_a_terrain_error(tmp_path):
    buf = io.BytesIO()
    Image.fromarray(np.random.default_rng(3).integers(0, 255, (64, 64, 3), dtype=np.uint8)).save(
        buf, format="PNG"
    )
    path = tmp_path / "cut.png"
    path.write_bytes(buf.getvalue()[: len(buf.getvalue()) // 2])
    with pytest.raises(TerrainError) as excinfo:
        load_terrain(path)
    one_line_error(excinfo, str(path))


# ----- arrays ----------------------------------------------------------------------------------


def test_npy_and_csv_are_taken_as_metres(tmp_path):
    z = np.arange(12.0).reshape(3, 4) * 0.7 - 1.0  # no rescaling: -1 m .. 6.7 m
    np.save(tmp_path / "a.npy", z)
    np.savetxt(tmp_path / "a.csv", z, delimiter=",", header="row 0 = south")
    for path in (tmp_path / "a.npy", tmp_path / "a.csv"):
        t = load_terrain(path, grid=(3, 4), elevation_range_m=(0, 0.5))
        np.testing.assert_allclose(t.elevation_m, z)


def test_npy_is_resampled_only_when_the_shape_differs(tmp_path):
    z = np.arange(16.0).reshape(4, 4)
    np.save(tmp_path / "z.npy", z)
    down = load_terrain(tmp_path / "z.npy", grid=(2, 2)).elevation_m
    np.testing.assert_allclose(down, z.reshape(2, 2, 2, 2).mean(axis=(1, 3)))
    np.save(tmp_path / "small.npy", np.array([[0.0, 2.0], [4.0, 6.0]]))
    up = load_terrain(tmp_path / "small.npy", grid=(3, 3)).elevation_m
    np.testing.assert_allclose(up, [[0, 1, 2], [2, 3, 4], [4, 5, 6]])


@pytest.mark.parametrize(
    "writer",
    [
        lambda p: np.save(p.with_suffix(".npy"), np.zeros((3, 3, 3))),
        lambda p: np.save(p.with_suffix(".npy"), np.zeros(5)),
        lambda p: np.save(p.with_suffix(".npy"), np.array([[0, np.nan], [0, 0]])),
        lambda p: np.save(p.with_suffix(".npy"), np.array([{"a": 1}], dtype=object)),
        lambda p: p.with_suffix(".npy").write_bytes(b"\x93NUMPY garbage"),
        lambda p: p.with_suffix(".csv").write_text("1,2\n3,oops\n"),
        lambda p: p.with_suffix(".csv").write_text("1,2,3\n"),
        lambda p: p.with_suffix(".csv").write_text("1,2\n3\n"),
        lambda p: p.with_suffix(".csv").write_bytes(b"\xff\xfe\x00\x81"),
    ],
)
def test_bad_arrays_are_terrain_errors(tmp_path, writer):
    writer(tmp_path / "bad")
    path = next(tmp_path.iterdir())
    with pytest.raises(TerrainError) as excinfo:
        load_terrain(path)
    one_line_error(excinfo, str(path))



@pytest.mark.parametrize("suffix", [".npy", ".csv"])
def test_array_in_grey_levels_is_flagged_and_rescale_scales_it(tmp_path, suffix):
    z = np.arange(16.0).reshape(4, 4) * 17.0  # 0 .. 255: an 8-bit tile, not metres
    path = tmp_path / f"tile{suffix}"
    np.save(path, z) if suffix == ".npy" else np.savetxt(path, z, delimiter=",")
    raw = load_terrain(path, grid=(4, 4))
    assert raw.read_as_metres and raw.outside_paper_range and raw.source == str(path)
    warning = units_warning(raw)
    assert warning.startswith("warning: terrain 'tile'") and "\n" not in warning
    assert "0 to 255 m" in warning and RESCALE_OPTION in warning
    scaled = load_terrain(path, grid=(4, 4), rescale=True)
    np.testing.assert_allclose(scaled.elevation_m, z / 255 * 0.5, rtol=1e-15)
    assert scaled.elevation_m.min() == 0.0 and scaled.elevation_m.max() == 0.5
    assert not scaled.read_as_metres and units_warning(scaled) is None
    assert scaled.source == f"{path} (rescaled from 0 to 255 onto 0 to 0.5 m)"
    wide = load_terrain(path, grid=(4, 4), rescale=True, elevation_range_m=(1.0, 2.0))
    assert (wide.elevation_m.min(), wide.elevation_m.max()) == (1.0, 2.0)


@pytest.mark.parametrize("low, high, flagged", [
    (0.0, 0.5, False), (-0.05, 0.55, False), (0.1, 0.3, False),
    (-0.051, 0.5, True), (0.0, 0.551, True), (0.0, 1.0, True), (0.0, 50.0, True),
])
def test_paper_range_tolerance(tmp_path, low, high, flagged):
    np.save(tmp_path / "t.npy", np.array([[low, high], [high, low]]))
    t = load_terrain(tmp_path / "t.npy", grid=(2, 2))
    assert t.outside_paper_range is flagged and (units_warning(t) is not None) is flagged


def test_only_array_files_are_read_as_metres(tmp_path):
    image = load_terrain(save_image(tmp_path / "hand.png", hand_image()), grid=(2, 2),
                         elevation_range_m=(0.0, 5.0))
    assert not image.read_as_metres and units_warning(image) is None  # min-maxed, whatever range
    assert units_warning(Terrain("code", np.full((2, 2), 300.0))) is None  # built in code: trusted
    for name in EMBEDDED_TERRAINS:
        shipped = load_named(name)
        assert shipped.read_as_metres and units_warning(shipped) is None, name
        again = load_named(name, rescale=True)  # already 0 to 0.5 m: nothing to scale
        assert np.array_equal(again.elevation_m, shipped.elevation_m) and again.source == shipped.source


def test_missing_and_unsupported_files(tmp_path):
    with pytest.raises(TerrainError, match="no such terrain file"):
        load_terrain(tmp_path / "nothing.npy")
    (tmp_path / "x.txt").write_text("1")
    with pytest.raises(TerrainError, match="unsupported terrain file type"):
        load_terrain(tmp_path / "x.txt")


# ----- SRTM ------------------------------------------------------------------------------------


def srtm_tile(n=1201) -> np.ndarray:
    """Heights rising from north (file row 0) to south, with a 500 m block in the north-east."""
    rows = np.arange(n, dtype=np.int16)[:, None]
    tile = np.broadcast_to(rows, (n, n)).copy()
    tile[100:300, 900:1100] = 500  # a plateau in the north-east, constant inside
    return tile


def write_hgt(path: Path, tile: np.ndarray) -> Path:
    data = tile.astype(">i2").tobytes()
    if path.name.endswith(".gz"):
        path.write_bytes(gzip.compress(data))
    else:
        path.write_bytes(data)
    return path


def test_hgt_ramp_against_an_independent_area_average(tmp_path):
    # heights depend on the file row only, so the 2-D area average is the 1-D one of a column
    rows = np.arange(1201, dtype=np.int16) * 3 + 100
    tile = np.broadcast_to(rows[:, None], (1201, 1201))
    t = load_terrain(write_hgt(tmp_path / "N00E000.hgt", tile))
    assert t.name == "N00E000" and t.shape == (50, 50)
    south_first = rows[::-1].astype(np.float64)
    profile = np.repeat(south_first, 50).reshape(50, 1201).mean(axis=1)
    ref = 0.5 * (profile - profile.min()) / (profile.max() - profile.min())
    np.testing.assert_allclose(t.elevation_m, np.broadcast_to(ref[:, None], (50, 50)), atol=1e-12)
    # file row 0 (north, lowest) is now the last row
    assert t.elevation_m[0, 0] == pytest.approx(0.5) and t.elevation_m[-1, 0] == pytest.approx(0.0)


def test_hgt_flip_box_and_min_max(tmp_path):
    tile = srtm_tile()
    t = load_terrain(write_hgt(tmp_path / "N00E001.hgt", tile))
    assert t.elevation_m.min() == 0.0 and t.elevation_m.max() == 0.5
    # row 0 is south (the high end of the ramp) and the plateau lies in the north-east
    assert t.elevation_m[0].mean() > t.elevation_m[-1].mean()
    assert t.elevation_m[38:44, 38:45].mean() > t.elevation_m[38:44, 0:7].mean()


def test_hgt_voids_take_the_nearest_valid_height(tmp_path):
    tile = srtm_tile()
    holed = tile.copy()
    holed[150:250, 950:1050] = -32768  # inside the 500 m plateau
    holed[1195:1201, 0:5] = -32768  # a corner of the 1195..1200 m southern edge rows
    ref = load_terrain(write_hgt(tmp_path / "ref.hgt", tile)).elevation_m
    got = load_terrain(write_hgt(tmp_path / "holed.hgt", holed)).elevation_m
    np.testing.assert_allclose(got, ref, atol=2e-4)
    assert got.min() == 0.0


def test_hgt_gz_equals_hgt(tmp_path):
    tile = srtm_tile()
    tile[600, 600] = -32768
    a = load_terrain(write_hgt(tmp_path / "N10W020.hgt", tile))
    b = load_terrain(write_hgt(tmp_path / "N10W020.hgt.gz", tile))
    assert b.name == "N10W020"
    np.testing.assert_array_equal(a.elevation_m, b.elevation_m)


def test_one_arc_second_hgt(tmp_path):
    tile = np.zeros((3601, 3601), dtype=np.int16)
    tile[:1800] = 1000  # the northern half is high
    t = load_terrain(write_hgt(tmp_path / "N01E001.hgt", tile))
    assert t.shape == (50, 50)
    np.testing.assert_allclose(t.elevation_m[:24], 0.0, atol=1e-12)
    np.testing.assert_allclose(t.elevation_m[26:], 0.5, atol=1e-12)


@pytest.mark.parametrize(
    "content",
    [
        np.zeros((100, 100), ">i2").tobytes(),
        np.zeros((1201, 1200), ">i2").tobytes(),
        np.zeros((1201, 1201), ">i2").tobytes() + b"\x00",
        b"",
    ],
)
def test_wrong_size_hgt_is_a_terrain_error(tmp_path, content):
    path = tmp_path / "N00E000.hgt"
    path.write_bytes(content)
    with pytest.raises(TerrainError) as excinfo:
        load_terrain(path)
    one_line_error(excinfo, str(path), "1201x1201")


def test_all_void_and_corrupt_gz_are_terrain_errors(tmp_path):
    path = write_hgt(tmp_path / "void.hgt", np.full((1201, 1201), -32768, np.int16))
    with pytest.raises(TerrainError) as excinfo:
        load_terrain(path)
    one_line_error(excinfo, str(path), "void")
    bad = tmp_path / "bad.hgt.gz"
    bad.write_bytes(b"\x1f\x8b\x08\x00 definitely not deflate")
    with pytest.raises(TerrainError) as excinfo:
        load_terrain(bad)
    one_line_error(excinfo, str(bad))
    short = tmp_path / "short.hgt.gz"
    short.write_bytes(gzip.compress(np.zeros((1201, 1201), ">i2").tobytes())[:-20])
    with pytest.raises(TerrainError):
        load_terrain(short)


def test_terrain_stem():
    assert terrain_stem(Path("a/N37W112.hgt.gz")) == "N37W112"
    assert terrain_stem(Path("N17E102.PNG")) == "N17E102"
    assert terrain_stem(Path("my.terrain.npy")) == "my.terrain"


# ----- synthetic -------------------------------------------------------------------------------


def test_recipes_are_the_embedded_terrains():
    assert tuple(synthetic.RECIPES) == EMBEDDED_TERRAINS
    assert DEFAULT_TERRAIN in EMBEDDED_TERRAINS


@pytest.mark.parametrize("name", EMBEDDED_TERRAINS)
def test_synthetic_terrains_meet_the_constraints(name):
    t = load_named(name)
    z = t.elevation_m
    assert t.name == name and t.shape == (50, 50)
    assert z.min() == 0.0 and z.max() == 0.5
    assert 0.15 <= t.untraversable_fraction(0.15) <= 0.40
    assert synthetic.feasible_path_exists(t, (-5.0, -6.0), (6.0, 6.0), 0.15)
    assert synthetic.feasible_path_exists(t, t.default_start[:2], t.default_goal)
    assert synthetic.constraint_violations(z) == []


@pytest.mark.parametrize("name", EMBEDDED_TERRAINS)
def test_regenerating_reproduces_the_shipped_files(name):
    shipped = np.load(registry.shipped_folder() / f"{name}.npy")
    made = synthetic.make(name, seed=0)
    assert made.dtype == shipped.dtype == np.float64
    np.testing.assert_array_equal(made, shipped)


def test_regeneration_script_writes_identical_bytes(tmp_path, capsys):
    synthetic.main(["--out", str(tmp_path)])
    for name in EMBEDDED_TERRAINS:
        assert (tmp_path / f"{name}.npy").read_bytes() == (
            registry.shipped_folder() / f"{name}.npy"
        ).read_bytes()
    assert not [p for p in tmp_path.iterdir() if p.suffix != ".npy"]


def test_synthetic_terrains_have_their_character():
    blocked = {name: load_named(name).untraversable() for name in EMBEDDED_TERRAINS}
    eight = np.ones((3, 3), dtype=bool)
    # hills: many separate bumps
    assert 15 <= label(blocked["hills"], structure=eight)[1] <= 30
    # ridge: one region, elongated (principal axes at least 4:1)
    regions, count = label(blocked["ridge"], structure=eight)
    assert count == 1
    iy, ix = np.nonzero(blocked["ridge"])
    eig = np.linalg.eigvalsh(np.cov(np.vstack([ix, iy])))
    assert math.sqrt(eig[1] / eig[0]) >= 4
    # rolling: gentler than the hills everywhere
    steepest = {n: np.abs(np.gradient(load_named(n).elevation_m)).max() for n in ("hills", "rolling")}
    assert steepest["rolling"] < 0.5 * steepest["hills"]


def test_make_is_seeded():
    np.testing.assert_array_equal(synthetic.make("rolling", 3), synthetic.make("rolling", 3))
    assert not np.array_equal(synthetic.make("rolling", 3), synthetic.make("rolling", 4))
    t = synthetic.make_terrain("ridge", 2)
    assert t.source == "synthetic:ridge seed=2" and synthetic.constraint_violations(t.elevation_m) == []
    with pytest.raises(RegistryError, match="hills, rolling, ridge"):
        synthetic.make("dunes")


def test_feasible_path_exists_on_hand_grids():
    free = np.zeros((50, 50))
    start, goal = (-5.0, -6.0), (6.0, 6.0)
    assert synthetic.feasible_path_exists(free, start, goal)
    wall = free.copy()
    wall[:, 25] = 0.5  # a north-south wall between start (x=-5) and goal (x=6)
    assert not synthetic.feasible_path_exists(wall, start, goal)
    gap = wall.copy()
    gap[40, 25] = 0.0
    assert synthetic.feasible_path_exists(gap, start, goal)
    diagonal = np.full((50, 50), 0.5)  # free disks at start and goal joined by a diagonal chain
    t = Terrain("d", diagonal)
    points = t.grid_points()
    near = (np.hypot(*(points - start).T) <= 1.0) | (np.hypot(*(points - goal).T) <= 1.0)
    diagonal = np.where(near.reshape(50, 50), 0.0, diagonal)
    for k in range(50):
        diagonal[k, k] = 0.0  # x = y line: 8-connected only
    assert synthetic.feasible_path_exists(diagonal, start, goal)
    blocked_start = free.copy()
    ix, iy = np.argmin(np.abs(t.x_m - (-5.0))), np.argmin(np.abs(t.y_m - (-6.0)))
    blocked_start[iy, ix] = 0.2
    assert not synthetic.feasible_path_exists(blocked_start, start, goal)
    crowded = free.copy()
    crowded[iy, ix + 1] = 0.2  # about 0.3 m from the start point: inside the 0.6 m disk
    assert not synthetic.feasible_path_exists(crowded, start, goal)
    assert synthetic.feasible_path_exists(crowded, start, goal, clearance_m=0.0)
    assert synthetic.feasible_path_exists(crowded, start, goal, z_safe=0.25)
    assert not synthetic.feasible_path_exists(free, (-11.0, 0.0), goal)


# ----- registry --------------------------------------------------------------------------------


def test_shipped_folder_holds_the_embedded_terrains():
    folder = registry.shipped_folder()
    assert folder is not None
    assert {f"{n}.npy" for n in EMBEDDED_TERRAINS} <= {p.name for p in folder.iterdir()}
    assert (folder / "README.md").is_file()
    assert registry.search_path()[0] == folder


def test_shipped_folder_falls_back_to_the_checkout(monkeypatch):
    monkeypatch.setattr(registry.importlib.util, "find_spec", lambda name: None)
    folder = registry.shipped_folder()
    assert folder == Path(registry.__file__).resolve().parents[2] / "terrains"


def test_search_path_order_and_missing_folders(tmp_path, monkeypatch):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    monkeypatch.setenv(registry.ENV_VAR, os.pathsep.join([str(b), str(tmp_path / "gone"), "", str(a)]))
    assert registry.search_path() == [registry.shipped_folder(), b, a]


def test_available_names_and_earlier_folders_win(tmp_path, monkeypatch):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    np.save(a / "mesa.npy", np.full((4, 4), 1.0))
    np.save(b / "mesa.npy", np.full((4, 4), 2.0))
    np.save(b / "hills.npy", np.full((4, 4), 3.0))  # cannot shadow the shipped hills
    write_hgt(b / "N01W001.hgt.gz", srtm_tile())
    (b / "notes.txt").write_text("not a terrain")
    monkeypatch.setenv(registry.ENV_VAR, os.pathsep.join([str(a), str(b)]))
    names = available()
    assert set(names) == set(EMBEDDED_TERRAINS) | {"mesa", "N01W001"}
    assert names["mesa"] == a / "mesa.npy"
    assert names["hills"].parent == registry.shipped_folder()
    mesa = load_named("mesa", grid=(4, 4))
    assert mesa.name == "mesa" and mesa.elevation_m.max() == 1.0
    assert load_named("N01W001").name == "N01W001"
    assert load_named("n01w001").name == "N01W001"  # a unique case-insensitive match


def test_resolve_accepts_paths_and_rejects_unknown_names(tmp_path, monkeypatch):
    monkeypatch.setenv(registry.ENV_VAR, str(tmp_path))
    own = tmp_path / "elsewhere" / "crater.csv"
    own.parent.mkdir()
    np.savetxt(own, np.eye(3), delimiter=",")
    assert registry.resolve(own) == own
    assert registry.resolve(str(own)) == own
    assert load_named(own, grid=(3, 3)).name == "crater"
    with pytest.raises(TerrainError) as excinfo:
        load_named("atlantis")
    message = one_line_error(excinfo, "unknown terrain 'atlantis'", "BIPEDNAV_TERRAIN_PATH")
    assert "available: hills, ridge, rolling" in message
    with pytest.raises(TerrainError, match="no such terrain file"):
        registry.resolve(tmp_path / "missing.png")
    assert issubclass(TerrainError, BipednavError)


# ----- the paper's terrains --------------------------------------------------------------------


def paper_terrain_or_skip(name: str) -> Terrain:
    if name not in available():
        pytest.skip(f"{name} not on BIPEDNAV_TERRAIN_PATH")
    return load_named(name)


@pytest.mark.parametrize("name", PAPER_TERRAINS)
def test_paper_terrains_load(name):
    t = paper_terrain_or_skip(name)
    assert t.name == name and t.shape == (50, 50)
    assert t.extent_m == (-10.0, 10.0, -10.0, 10.0)
    assert t.elevation_m.min() == 0.0 and t.elevation_m.max() == 0.5
    assert 0.05 < t.untraversable_fraction(0.15) < 0.6
    assert units_warning(t) is None  # an image: min-maxed onto the paper's range


@pytest.mark.parametrize("name", PAPER_TERRAINS)
def test_paper_terrains_match_an_independent_preprocessing(name):
    # flip, exact 6x6 block means of the 300x300 luma, min-max; Pillow rounds to 8 bits on the
    # way, so the two agree to within one grey level
    t = paper_terrain_or_skip(name)
    rgb = np.asarray(Image.open(available()[name]).convert("RGB"), dtype=np.float64)[::-1]
    luma = rgb @ np.array([0.299, 0.587, 0.114])
    blocks = luma.reshape(50, 6, 50, 6).mean(axis=(1, 3))
    ref = 0.5 * (blocks - blocks.min()) / (blocks.max() - blocks.min())
    one_level_m = 0.5 / (blocks.max() - blocks.min())
    assert np.abs(t.elevation_m - ref).max() <= 1.5 * one_level_m
