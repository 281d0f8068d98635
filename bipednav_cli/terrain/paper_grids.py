"""The shipped grids of the paper's terrains: each image of a folder, through our image loader,
saved as a 50 x 50 array of elevations in metres.

`paper_grid(image)` is `load_terrain(image, grid=(50, 50))`'s elevation: the preprocessing of the
paper's research code (see `loaders`): flip, box-resize to 50 x 50, 8-bit luma, and min-max,
z = 0.5 m (L - min L) / (max L - min L), laid over [-10, 10]^2 m. The array is saved as is
(float64, `np.save`), so loading NAME.npy back gives the very same numbers, already in
[0, 0.5] m, and no units warning.

`python -m bipednav_cli.terrain.paper_grids --from DIR --out DIR [NAME ...]` writes
OUT/NAME.npy for every image in DIR (or only the named ones); the repository's terrains/ folder
holds the result for the paper's three images, with their provenance in terrains/README.md.
Which images there are is read from the folder, never from a list of names here.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..errors import BipednavError, TerrainError
from ..outputs import atomic_file
from .loaders import IMAGE_SUFFIXES, load_terrain, terrain_stem, terrain_suffix

GRID = (50, 50)
"""The paper's node grid, (ny, nx)."""


def paper_grid(image: Path) -> np.ndarray:
    """The (50, 50) float64 elevation grid in metres of the terrain image `image`:
    z = 0.5 m (L - min L) / (max L - min L) of the flipped, box-resized 8-bit luma L."""
    return load_terrain(image, grid=GRID).elevation_m


def terrain_images(folder: Path, names: list[str] | None = None) -> dict[str, Path]:
    """Name -> image file for every terrain image in `folder` (sorted by file name; the first of
    a name wins), or for `names` only; a name with no image there is a `TerrainError`."""
    folder = Path(folder)
    if not folder.is_dir():
        raise TerrainError(f"{folder}: no such folder of terrain images")
    found: dict[str, Path] = {}
    for path in sorted(folder.iterdir()):
        if not path.name.startswith(".") and path.is_file() and terrain_suffix(path) in IMAGE_SUFFIXES:
            found.setdefault(terrain_stem(path), path)
    if not names:
        return found
    missing = [name for name in names if name not in found]
    if missing:
        raise TerrainError(
            f"{folder}: no terrain image named {', '.join(missing)}; found: {', '.join(found) or 'none'}"
        )
    return {name: found[name] for name in names}


def write_paper_grids(source: Path, out: Path, names: list[str] | None = None) -> list[Path]:
    """Write out/NAME.npy = `paper_grid(image)` for each of `terrain_images(source, names)`,
    each atomically; returns the files written."""
    images = terrain_images(source, names)
    if not images:
        raise TerrainError(f"{source}: holds no terrain images")
    written = []
    for name, image in images.items():
        target = Path(out) / f"{name}.npy"
        grid = paper_grid(image)
        with atomic_file(target) as tmp:
            with open(tmp, "wb") as fh:
                np.save(fh, grid, allow_pickle=False)
        written.append(target)
    return written


def main(argv: list[str] | None = None) -> None:
    """Make the shipped 50 x 50 grids (NAME.npy, metres) of the terrain images in a folder."""
    parser = argparse.ArgumentParser(prog="python -m bipednav_cli.terrain.paper_grids",
                                     description=main.__doc__)
    parser.add_argument("--from", dest="source", type=Path, required=True,
                        help="folder of terrain images (e.g. the paper's three)")
    parser.add_argument("--out", type=Path, required=True, help="folder to write NAME.npy into")
    parser.add_argument("names", nargs="*", help="only these images (by name without suffix)")
    args = parser.parse_args(argv)
    try:
        written = write_paper_grids(args.source, args.out, args.names)
    except BipednavError as exc:
        parser.exit(1, f"error: {exc}\n")
    for path in written:
        print(path)


if __name__ == "__main__":
    main()
