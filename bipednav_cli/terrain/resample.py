"""Resampling a 2-D elevation array to another shape, one axis at a time, as a linear map.

Each axis is resampled by a matrix W (n_out, n_in), so `out = W_y @ a @ W_x.T`:

* box (area average), for shrinking an axis: input sample i is the cell [i, i+1) and output
  sample j the cell [j*r, (j+1)*r) with r = n_in / n_out, so
  W[j, i] = |[i, i+1) & [j*r, (j+1)*r)| / r  (each row sums to 1). For a whole-number ratio this is
  Pillow's BOX filter; for other ratios Pillow instead gives whole weight to the samples whose
  centres fall in the cell, where this splits a sample between the cells it straddles;
* linear, for growing an axis: the end samples stay on the end nodes, input position
  p_j = j * (n_in - 1) / (n_out - 1), W[j, floor(p_j)] = 1 - f, W[j, floor(p_j) + 1] = f
  with f = p_j - floor(p_j).

`resample(a, shape)` picks box per axis where it shrinks and linear where it grows, and leaves an
axis of the right length alone.
"""

from __future__ import annotations

import numpy as np


def box_weights(n_in: int, n_out: int) -> np.ndarray:
    """(n_out, n_in) area-average weights W[j, i] = |[i, i+1) & [j r, (j+1) r)| / r, r = n_in / n_out."""
    ratio = n_in / n_out
    lo_out = np.arange(n_out)[:, None] * ratio
    hi_out = lo_out + ratio
    lo_in = np.arange(n_in)[None, :].astype(np.float64)
    overlap = np.clip(np.minimum(hi_out, lo_in + 1.0) - np.maximum(lo_out, lo_in), 0.0, None)
    return overlap / overlap.sum(axis=1, keepdims=True)


def linear_weights(n_in: int, n_out: int) -> np.ndarray:
    """(n_out, n_in) end-aligned linear-interpolation weights at p_j = j (n_in - 1) / (n_out - 1)."""
    w = np.zeros((n_out, n_in))
    if n_in == 1 or n_out == 1:
        w[:, 0] = 1.0
        return w
    p = np.arange(n_out) * (n_in - 1) / (n_out - 1)
    i = np.minimum(np.floor(p).astype(np.intp), n_in - 2)
    f = p - i
    rows = np.arange(n_out)
    w[rows, i] = 1.0 - f
    w[rows, i + 1] += f
    return w


def axis_weights(n_in: int, n_out: int) -> np.ndarray:
    """The weights for one axis: identity if n_out == n_in, box if it shrinks, linear if it grows."""
    if n_out == n_in:
        return np.eye(n_in)
    if n_out < n_in:
        return box_weights(n_in, n_out)
    return linear_weights(n_in, n_out)


def box_resample(a: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Area average of `a` (ny_in, nx_in) to `shape` (ny, nx): W_y @ a @ W_x.T with box weights."""
    a = np.asarray(a, dtype=np.float64)
    return box_weights(a.shape[0], shape[0]) @ a @ box_weights(a.shape[1], shape[1]).T


def resample(a: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """`a` resampled to `shape`, per axis box where it shrinks and linear where it grows."""
    a = np.asarray(a, dtype=np.float64)
    if a.shape == tuple(shape):
        return a.copy()
    return axis_weights(a.shape[0], shape[0]) @ a @ axis_weights(a.shape[1], shape[1]).T
