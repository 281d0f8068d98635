"""The terrain file loaders: images (the paper's preprocessing), arrays read as metres, SRTM tiles."""

from __future__ import annotations

import gzip
import io
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from bipednav_cli.errors import TerrainError
from bipednav_cli.terrain import RESCALE_OPTION, Terrain, load_named, load_terrain, units_warning
from bipednav_cli.terrain.loaders import min_max, terrain_stem
from bipednav_cli.terrain.registry import shipped_folder
from terrain_helpers import one_line_error, srtm_tile, write_hgt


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
    for path in sorted(shipped_folder().glob("*.npy")):  # the synthetic and the paper's grids
        shipped = load_named(path.stem)
        assert shipped.read_as_metres and units_warning(shipped) is None, path.name
        again = load_named(path.stem, rescale=True)  # already 0 to 0.5 m: nothing to scale
        assert np.array_equal(again.elevation_m, shipped.elevation_m) and again.source == shipped.source


def test_missing_and_unsupported_files(tmp_path):
    with pytest.raises(TerrainError, match="no such terrain file"):
        load_terrain(tmp_path / "nothing.npy")
    (tmp_path / "x.txt").write_text("1")
    with pytest.raises(TerrainError, match="unsupported terrain file type"):
        load_terrain(tmp_path / "x.txt")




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
