"""The project's own seeded terrains, `hills`, `rolling` and `ridge`, and the path-feasibility test.

Each recipe draws a raw height field on the paper's grid (50 x 50 nodes over [-10, 10]^2 m) from
a NumPy Generator, then normalises it to t = (f - min f) / (max f - min f) and to
z = 0.5 m * t^gamma, rounded to 1 micrometre (so the files are the same on every machine, even
where the last bit of `exp` differs). `make(name, seed)` draws candidates from the seed's
"terrain" stream, `bipednav_cli.seeding.rng(seed, "terrain")`, until one meets every constraint:

* elevation spans exactly [0, 0.5] m;
* 15 % to 40 % of the nodes lie above z_safe = 0.15 m (untraversable);
* `feasible_path_exists(start=(-5, -6), goal=(6, 6))`: the start and goal nodes and every node
  within 0.6 m of them are traversable and one 8-connected region of traversable nodes holds both.

The recipes:
  hills:   15 to 30 separate Gaussian bumps, f = sum_k a_k exp(-|p - c_k|^2 / (2 s_k^2)), centres
           at least 3 m apart, s_k in [0.5, 0.9] m, a_k in [0.6, 1.0], gamma = 1;
  rolling: a low-frequency Fourier field, f = sum_k a_k cos(2 pi k . p / 30 m + phi_k) over integer
           wave vectors 0 < |k| <= 3 (at most 2 cycles across the map) with a_k ~ N(0, 1) / (1 + |k|^2),
           gamma in [1.5, 2.5], so lows are broad and highs gradual;
  ridge:   one elongated crest across the map along a random line, f = (1 + 0.25 sin(2 pi u / L + phi))
           exp(-s^2 / (2 w^2)) + 0.2 b, with s the distance from the line, u the position along it,
           w in [1.0, 1.8] m, L in [12, 25] m and b a rolling field normalised to [0, 1], gamma = 1.

`python -m bipednav_cli.terrain.synthetic [--out DIR]` rewrites the shipped files
terrains/{hills,rolling,ridge}.npy from seed 0.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import RegistryError, TerrainError
from ..seeding import rng
from ..outputs import atomic_file
from .grid import Terrain

GRID = (50, 50)
EXTENT_M = (-10.0, 10.0, -10.0, 10.0)
ELEVATION_MAX_M = 0.5
Z_SAFE = 0.15
UNTRAVERSABLE_FRACTION = (0.15, 0.40)
START_XY = (-5.0, -6.0)
GOAL_XY = (6.0, 6.0)
CLEARANCE_M = 0.6
SHIPPED_SEED = 0
MAX_CANDIDATES = 1000

Recipe = Callable[[np.random.Generator], np.ndarray]


def feasible_path_exists(
    terrain: Terrain | np.ndarray,
    start_xy: tuple[float, float],
    goal_xy: tuple[float, float],
    z_safe: float = Z_SAFE,
    *,
    clearance_m: float = CLEARANCE_M,
) -> bool:
    """Whether an 8-connected chain of traversable nodes (elevation <= z_safe) joins start and goal.

    Also requires the nodes nearest to `start_xy` and `goal_xy`, and every node within
    `clearance_m` of them, to be traversable, and both points to lie inside the extent. A bare
    array is taken as a grid over the paper's extent, [-10, 10]^2 m.
    """
    from scipy.ndimage import label

    if not isinstance(terrain, Terrain):
        terrain = Terrain("array", terrain, EXTENT_M)
    free = ~terrain.untraversable(z_safe)
    points = terrain.grid_points()
    nodes = []
    for xy in (start_xy, goal_xy):
        p = np.asarray(xy, dtype=np.float64)
        if not bool(terrain.contains(p)):
            return False
        distance = np.hypot(*(points - p).T).reshape(terrain.shape)
        node = np.unravel_index(np.argmin(distance), terrain.shape)
        if not free[node] or not np.all(free[distance <= clearance_m]):
            return False
        nodes.append(node)
    regions, _ = label(free, structure=np.ones((3, 3), dtype=bool))
    return bool(regions[nodes[0]] == regions[nodes[1]])


def constraint_violations(elevation_m: np.ndarray) -> list[str]:
    """The constraints of the module docstring that `elevation_m` (on the paper's grid) breaks."""
    z = np.asarray(elevation_m)
    problems = []
    if z.shape != GRID:
        return [f"shape {z.shape} is not {GRID}"]
    if z.min() != 0.0 or z.max() != ELEVATION_MAX_M:
        problems.append(f"elevation spans [{z.min()}, {z.max()}] m, not [0, {ELEVATION_MAX_M}]")
    fraction = float(np.mean(z > Z_SAFE))
    lo, hi = UNTRAVERSABLE_FRACTION
    if not lo <= fraction <= hi:
        problems.append(f"{fraction:.1%} of nodes above {Z_SAFE} m, not {lo:.0%} to {hi:.0%}")
    if not feasible_path_exists(z, START_XY, GOAL_XY, Z_SAFE):
        problems.append(f"no feasible path from {START_XY} to {GOAL_XY}")
    return problems


def make(
    name: str, seed: int = SHIPPED_SEED, *, generator: np.random.Generator | None = None
) -> np.ndarray:
    """The (50, 50) elevation grid in metres of synthetic terrain `name` for `seed`.

    Draws candidates from `generator` (default `rng(seed, "terrain")`) with the recipe `name` of
    `RECIPES` and returns the first with no `constraint_violations`.
    """
    try:
        recipe = RECIPES[name]
    except KeyError:
        raise RegistryError(
            f"unknown synthetic terrain {name!r}; valid: {', '.join(RECIPES)}"
        ) from None
    gen = generator if generator is not None else rng(seed, "terrain")
    for _ in range(MAX_CANDIDATES):
        elevation = recipe(gen)
        if not constraint_violations(elevation):
            return elevation
    raise TerrainError(
        f"no {name} terrain met the constraints in {MAX_CANDIDATES} candidates (seed {seed})"
    )


def make_terrain(name: str, seed: int = SHIPPED_SEED) -> Terrain:
    """`make(name, seed)` as a `Terrain` over the paper's extent, source "synthetic:NAME seed=SEED"."""
    return Terrain(name, make(name, seed), EXTENT_M, source=f"synthetic:{name} seed={seed}")


# ----- recipes --------------------------------------------------------------------------------


def _nodes() -> tuple[np.ndarray, np.ndarray]:
    x_min, x_max, y_min, y_max = EXTENT_M
    return np.meshgrid(np.linspace(x_min, x_max, GRID[1]), np.linspace(y_min, y_max, GRID[0]))


def _normalise(f: np.ndarray, gamma: float = 1.0) -> np.ndarray:
    t = (f - f.min()) / (f.max() - f.min())
    return np.round(ELEVATION_MAX_M * t**gamma, 6)


def _hills(gen: np.random.Generator) -> np.ndarray:
    x, y = _nodes()
    count = int(gen.integers(15, 31))
    centres: list[np.ndarray] = []
    for _ in range(50 * count):
        c = gen.uniform(-9.0, 9.0, size=2)
        if all(np.hypot(*(c - d)) >= 3.0 for d in centres):
            centres.append(c)
            if len(centres) == count:
                break
    widths = gen.uniform(0.5, 0.9, size=len(centres))
    heights = gen.uniform(0.6, 1.0, size=len(centres))
    f = np.zeros_like(x)
    for (cx, cy), s, a in zip(centres, widths, heights):
        f += a * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * s**2))
    return _normalise(f)


def _fourier_field(gen: np.random.Generator, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    f = np.zeros_like(x)
    for kx in range(0, 4):
        for ky in range(-3, 4):
            k2 = kx * kx + ky * ky
            if k2 == 0 or k2 > 9 or (kx == 0 and ky < 0):
                continue
            a = gen.normal() / (1.0 + k2)
            phase = gen.uniform(0.0, 2 * np.pi)
            f += a * np.cos(2 * np.pi * (kx * x + ky * y) / 30.0 + phase)
    return f


def _rolling(gen: np.random.Generator) -> np.ndarray:
    x, y = _nodes()
    f = _fourier_field(gen, x, y)
    return _normalise(f, gamma=float(gen.uniform(1.5, 2.5)))


def _ridge(gen: np.random.Generator) -> np.ndarray:
    x, y = _nodes()
    angle = gen.uniform(0.0, np.pi)
    offset_m = gen.uniform(-4.0, 4.0)
    width_m = gen.uniform(1.0, 1.8)
    wavelength_m = gen.uniform(12.0, 25.0)
    phase = gen.uniform(0.0, 2 * np.pi)
    along = x * np.cos(angle) + y * np.sin(angle)
    across = -x * np.sin(angle) + y * np.cos(angle) - offset_m
    crest = 1.0 + 0.25 * np.sin(2 * np.pi * along / wavelength_m + phase)
    background = _fourier_field(gen, x, y)
    background = (background - background.min()) / (background.max() - background.min())
    f = crest * np.exp(-(across**2) / (2 * width_m**2)) + 0.2 * background
    return _normalise(f)


RECIPES: dict[str, Recipe] = {"hills": _hills, "rolling": _rolling, "ridge": _ridge}


# ----- shipping -------------------------------------------------------------------------------


def write_shipped(folder: Path, seed: int = SHIPPED_SEED) -> list[Path]:
    """Write `make(name, seed)` to folder/NAME.npy for every recipe, each atomically."""
    written = []
    for name in RECIPES:
        target = Path(folder) / f"{name}.npy"
        with atomic_file(target) as tmp:
            with open(tmp, "wb") as fh:
                np.save(fh, make(name, seed), allow_pickle=False)
        written.append(target)
    return written


def main(argv: list[str] | None = None) -> None:
    """Regenerate the shipped synthetic terrains (default: the repository's terrains/ folder)."""
    default_out = Path(__file__).resolve().parents[2] / "terrains"
    parser = argparse.ArgumentParser(
        prog="python -m bipednav_cli.terrain.synthetic", description=main.__doc__
    )
    parser.add_argument(
        "--out", type=Path, default=default_out, help=f"folder to write (default {default_out})"
    )
    args = parser.parse_args(argv)
    if not args.out.is_dir():
        parser.error(f"{args.out} is not a folder")
    for path in write_shipped(args.out):
        print(path)


if __name__ == "__main__":
    main()
