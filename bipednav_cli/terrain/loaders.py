"""Reading terrain files into `Terrain` grids, one reader per file suffix (the `READERS` registry).

Every reader returns an (ny, nx) float64 array in metres, row 0 = south, on the requested grid;
`load_terrain` lays it over `extent_m`. Whatever goes wrong in a file (missing, unreadable,
corrupt, wrong shape) becomes a one-line `TerrainError` naming the file.

Images (.png .jpg .jpeg .tif .tiff .bmp): the paper's preprocessing, reproduced with the same
Pillow calls as its research code, in this order:
  1. open and flip top to bottom (image row 0 is north; our row 0 is south);
  2. `resize((nx, ny), Image.BOX)` on the colour image: an area average per channel. For RGBA
     Pillow averages alpha-weighted (it resizes in premultiplied "RGBa" and divides back), so a
     transparent pixel does not pull its block towards black;
  3. `convert("L")`: 8-bit ITU-R 601 luma, L = (19595 R + 38470 G + 7471 B + 2^15) >> 16,
     i.e. round(0.299 R + 0.587 G + 0.114 B). Alpha is discarded, not composited;
  4. min-max to `elevation_range_m` = (lo, hi): z = lo + (L - min L) / (max L - min L) (hi - lo).
  The paper's three images are fully opaque (alpha 255 everywhere), so for them RGBA and RGB
  handling agree. Palette and bilevel images are expanded to RGB(A) first, because Pillow would
  otherwise silently resize them nearest-neighbour; 16-bit and float greyscale images (I, I;16,
  F) are converted to 32-bit float ("F") and box-resized by Pillow, skipping the 8-bit luma
  step, which would clip them.

SRTM (.hgt, .hgt.gz): big-endian int16 metres, 1201 x 1201 (3 arc-second) or 3601 x 3601
(1 arc-second) samples, row 0 = north (flipped). Void samples (-32768) take the value of the
nearest valid sample (Euclidean distance transform). Then, like the paper's images, the whole
1-degree tile is squashed onto the grid: area-average (box) down-sampling of the full tile to
(ny, nx) in float64, each output cell the overlap-weighted mean of the samples it covers (see
`resample.box_weights`; 1201 / 50 is no whole number), then min-max to `elevation_range_m`.
The result is relative, not metric: about 100 km of ground becomes 20 m and the tile's relief
becomes 0.5 m.

Arrays (.npy, .csv): a 2-D array of elevations in metres, row 0 = south, used as is (no
rescaling, `elevation_range_m` is ignored; the terrain is marked `read_as_metres`, so
`Terrain.outside_paper_range` can flag a tile in other units). Only if its shape differs from the
grid is it resampled, per axis box (area average) where it shrinks and end-aligned linear where
it grows. CSV is comma-separated numbers, lines starting with '#' are comments. With
`rescale=True` the resampled array is min-maxed to `elevation_range_m` like an image (step 4
above) and its `source` records the span it was scaled from; an array that already spans exactly
`elevation_range_m` is left as is.

A constant tile (max == min) of an image or SRTM file maps to `lo` everywhere (all zeros with
the default range).
"""

from __future__ import annotations

import gzip
import math
import warnings
import zlib
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import TerrainError
from .grid import Terrain
from .resample import box_resample, resample

Grid = tuple[int, int]
Range = tuple[float, float]
Reader = Callable[[Path, Grid, Range], np.ndarray]

SRTM_VOID = -32768
SRTM_SIZES = (1201, 3601)


def load_terrain(
    path: str | Path,
    name: str | None = None,
    grid: Grid = (50, 50),
    extent_m: tuple[float, float, float, float] = (-10.0, 10.0, -10.0, 10.0),
    elevation_range_m: Range = (0.0, 0.5),
    rescale: bool = False,
) -> Terrain:
    """Read the terrain file `path` onto a `grid` = (ny, nx) node grid spanning `extent_m`.

    The reader is chosen by suffix from `READERS`; see the module docstring for what each does.
    `name` defaults to the file name without its terrain suffix ("N37W112.hgt.gz" -> "N37W112").
    `rescale`: min-max an array file (.npy, .csv) to `elevation_range_m`,
    z = lo + (v - min v) / (max v - min v) (hi - lo), instead of reading its numbers as metres;
    images and SRTM tiles are min-maxed either way.
    """
    path = Path(path)
    suffix = terrain_suffix(path)
    if suffix is None:
        raise TerrainError(
            f"{path}: unsupported terrain file type; supported: {', '.join(READERS)}"
        )
    grid = _check_grid(grid)
    elevation_range_m = _check_range(elevation_range_m)
    if not path.is_file():
        raise TerrainError(f"{path}: no such terrain file")
    elevation = READERS[suffix](path, grid, elevation_range_m)
    source = str(path)
    as_metres = suffix in ARRAY_SUFFIXES
    if as_metres and rescale:
        elevation, source = _rescaled(elevation, source, elevation_range_m)
        as_metres = False
    return Terrain(
        name=name if name is not None else terrain_stem(path),
        elevation_m=elevation,
        extent_m=extent_m,
        source=source,
        read_as_metres=as_metres,
    )


def _rescaled(elevation: np.ndarray, source: str, elevation_range_m: Range) -> tuple[np.ndarray, str]:
    """`min_max(elevation)` and a source naming the span it came from; an array spanning exactly
    `elevation_range_m` already comes back unchanged (min-max would only move its last bits)."""
    v_min, v_max = float(elevation.min()), float(elevation.max())
    lo, hi = elevation_range_m
    if (v_min, v_max) == (lo, hi):
        return elevation, source
    return (min_max(elevation, elevation_range_m),
            f"{source} (rescaled from {v_min:g} to {v_max:g} onto {lo:g} to {hi:g} m)")


def terrain_suffix(path: Path) -> str | None:
    """The registered suffix of `path` (lower case, ".hgt.gz" counts as one), or None."""
    name = path.name.lower()
    for suffix in sorted(READERS, key=len, reverse=True):
        if name.endswith(suffix) and len(name) > len(suffix):
            return suffix
    return None


def terrain_stem(path: Path) -> str:
    """The file name without its registered suffix: "N17E102.png" -> "N17E102", "x.hgt.gz" -> "x"."""
    suffix = terrain_suffix(path)
    return path.name[: -len(suffix)] if suffix else path.stem


def min_max(values: np.ndarray, elevation_range_m: Range) -> np.ndarray:
    """lo + (v - min v) / (max v - min v) * (hi - lo); a constant array maps to lo everywhere."""
    lo, hi = elevation_range_m
    v = np.asarray(values, dtype=np.float64)
    v_min, v_max = float(v.min()), float(v.max())
    if v_max == v_min:
        return np.full(v.shape, lo, dtype=np.float64)
    return lo + (v - v_min) / (v_max - v_min) * (hi - lo)


# ----- images ---------------------------------------------------------------------------------


def _read_image(path: Path, grid: Grid, elevation_range_m: Range) -> np.ndarray:
    from PIL import Image

    ny, nx = grid
    try:
        with Image.open(path) as image:
            image.load()
            image = _IMAGE_MODES.get(image.mode, _as_is)(image)
            flipped = image.transpose(Image.Transpose.FLIP_TOP_BOTTOM)
            if flipped.mode in _FLOAT_MODES:
                small = flipped.convert("F").resize((nx, ny), Image.Resampling.BOX)
                values = np.asarray(small, dtype=np.float64)
            else:
                small = flipped.resize((nx, ny), Image.Resampling.BOX)
                values = np.asarray(small.convert("L"), dtype=np.float64)
    except (OSError, ValueError, SyntaxError, EOFError, Image.DecompressionBombError) as exc:
        raise TerrainError(f"{path}: cannot read image ({_reason(exc)})") from None
    return min_max(values, elevation_range_m)


def _as_is(image):
    return image


def _expand_palette(image):
    return image.convert("RGBA" if "transparency" in image.info else "RGB")


def _expand_bilevel(image):
    return image.convert("L")


# Modes Pillow would resize nearest-neighbour are expanded first; all others go through as is.
_IMAGE_MODES: dict[str, Callable] = {
    "P": _expand_palette,
    "PA": lambda image: image.convert("RGBA"),
    "1": _expand_bilevel,
}
_FLOAT_MODES = frozenset({"I", "I;16", "I;16B", "I;16L", "I;16N", "F"})


# ----- SRTM -----------------------------------------------------------------------------------


def _read_hgt(path: Path, grid: Grid, elevation_range_m: Range) -> np.ndarray:
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise TerrainError(f"{path}: cannot read SRTM tile ({_reason(exc)})") from None
    return _decode_hgt(path, raw, grid, elevation_range_m)


def _read_hgt_gz(path: Path, grid: Grid, elevation_range_m: Range) -> np.ndarray:
    try:
        with gzip.open(path, "rb") as fh:
            raw = fh.read()
    except (OSError, EOFError, zlib.error) as exc:
        raise TerrainError(f"{path}: cannot decompress SRTM tile ({_reason(exc)})") from None
    return _decode_hgt(path, raw, grid, elevation_range_m)


def _decode_hgt(path: Path, raw: bytes, grid: Grid, elevation_range_m: Range) -> np.ndarray:
    side = math.isqrt(len(raw) // 2)
    if len(raw) % 2 or side * side * 2 != len(raw) or side not in SRTM_SIZES:
        raise TerrainError(
            f"{path}: not an SRTM tile: {len(raw)} bytes, expected "
            + " or ".join(f"{n}x{n} int16 ({2 * n * n} bytes)" for n in SRTM_SIZES)
        )
    samples = np.frombuffer(raw, dtype=">i2").reshape(side, side)
    void = samples == SRTM_VOID
    if void.all():
        raise TerrainError(f"{path}: SRTM tile has no valid samples (all void)")
    heights = samples.astype(np.float64)
    if void.any():
        from scipy.ndimage import distance_transform_edt

        nearest = distance_transform_edt(void, return_distances=False, return_indices=True)
        heights = heights[tuple(nearest)]
    return min_max(box_resample(heights[::-1], grid), elevation_range_m)


# ----- arrays ---------------------------------------------------------------------------------


def _read_npy(path: Path, grid: Grid, elevation_range_m: Range) -> np.ndarray:
    try:
        array = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        # NumPy takes a file without its .npy header for a pickle, and says so, as it does of an
        # array of Python objects: neither is a grid of numbers, and pickles are never read
        reason = ("no NumPy array header" if "contains pickled" in str(exc)
                  else "an array of Python objects, not numbers" if "allow_pickle" in str(exc) else _reason(exc))
        raise TerrainError(f"{path}: cannot read .npy array ({reason})") from None
    return _array_to_grid(path, array, grid)


def _read_csv(path: Path, grid: Grid, elevation_range_m: Range) -> np.ndarray:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data": refused below
            array = np.loadtxt(path, delimiter=",", comments="#", dtype=np.float64, ndmin=2)
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise TerrainError(f"{path}: cannot read CSV elevations ({_reason(exc)})") from None
    return _array_to_grid(path, array, grid)


def _array_to_grid(path: Path, array: np.ndarray, grid: Grid) -> np.ndarray:
    if not isinstance(array, np.ndarray) or array.dtype.kind not in "iuf":
        raise TerrainError(f"{path}: expected a numeric array of elevations in metres")
    if array.ndim != 2 or min(array.shape) < 2:
        raise TerrainError(f"{path}: expected a 2-D array of at least 2x2, got shape {array.shape}")
    array = array.astype(np.float64)
    if not np.all(np.isfinite(array)):
        raise TerrainError(f"{path}: elevations contain NaN or infinite values")
    return resample(array, grid)


# ----- registry and checks --------------------------------------------------------------------

ARRAY_SUFFIXES = frozenset({".npy", ".csv"})
"""Suffixes whose files hold elevations in metres, read as they are unless `rescale`."""

READERS: dict[str, Reader] = {
    ".png": _read_image,
    ".jpg": _read_image,
    ".jpeg": _read_image,
    ".tif": _read_image,
    ".tiff": _read_image,
    ".bmp": _read_image,
    ".hgt": _read_hgt,
    ".hgt.gz": _read_hgt_gz,
    ".npy": _read_npy,
    ".csv": _read_csv,
}

IMAGE_SUFFIXES = frozenset(suffix for suffix, reader in READERS.items() if reader is _read_image)
"""Suffixes of the images read with the paper's preprocessing (`_read_image`)."""


def _check_grid(grid: Grid) -> Grid:
    try:
        ny, nx = (int(n) for n in grid)
    except (TypeError, ValueError):
        raise TerrainError(f"grid must be two integers (ny, nx), got {grid!r}") from None
    if ny < 2 or nx < 2:
        raise TerrainError(f"grid must be at least 2x2 nodes, got {ny}x{nx}")
    return ny, nx


def _check_range(elevation_range_m: Range) -> Range:
    try:
        lo, hi = (float(v) for v in elevation_range_m)
    except (TypeError, ValueError):
        raise TerrainError(f"elevation range must be two numbers, got {elevation_range_m!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise TerrainError(f"elevation range must be finite with lo < hi, got ({lo}, {hi})")
    return lo, hi


def _reason(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text and text[0] else type(exc).__name__
