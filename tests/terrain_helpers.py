"""Helpers shared by the terrain test files: one-line error checks and hand-made SRTM tiles."""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np

PAPER_TERRAINS = ("N17E102", "N24W102", "N37W112")
"""The paper's three terrains, shipped as grids made from their images."""


def one_line_error(excinfo, *needles: str) -> str:
    message = str(excinfo.value)
    assert "\n" not in message
    for needle in needles:
        assert needle in message
    return message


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
