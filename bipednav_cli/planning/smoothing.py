"""The paper's trajectory smoothing of an LDA-L-RRT* path (see `smooth_path`)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..locomotion.safety import SafetyLimits
from . import geometry
from .footholds import FootholdRule, foothold_rule_active
from .geometry import HEADING_TOL_RAD, segments_traversable, wrap_angle
from .protocols import HeightMap


@dataclasses.dataclass(frozen=True, eq=False)
class SmoothedPath:
    """A trajectory after the smoothing pass."""

    path: np.ndarray
    """(p, 3) apex waypoints (x, y, theta), from the start to the target."""
    anchors: np.ndarray
    """Indices into `path` of the kept waypoints w_0, w_i, ... (segment ends), first and last included."""
    replaced: np.ndarray
    """(len(anchors) - 1,) bool: whether the segment ending at each anchor was re-stepped."""


def smooth_path(
    path: np.ndarray,
    height_map: HeightMap,
    limits: SafetyLimits,
    *,
    segment_resolution_m: float | None = None,
) -> SmoothedPath:
    """The paper's trajectory smoothing of an LDA-L-RRT* path w_0, ..., w_l.

    d_safe, dtheta_safe and z_safe are those of `limits`. From the anchor w_a (first w_0) find
    the furthest i > a + 1 such that
      1. mu_z <= z_safe (and on the map) at every sample of the segment w_a -> w_i, sampled at
         `segment_resolution_m` (default a quarter grid cell) and at the new waypoints;
      2. |wrap(theta_a - theta_i)| <= dtheta_safe and |wrap(theta_i - theta_{i+1})| <= dtheta_safe
         (the paper's condition, on the waypoints' headings; the second is void for i = l);
      3. the heading changes the replacement creates stay within dtheta_safe:
         |wrap(phi - theta_a)| <= dtheta_safe and |wrap(theta_{i+1} - phi)| <= dtheta_safe, with
         phi = atan2(y_i - y_a, x_i - x_a) (the paper's Fig. 4(a) rejects w_3 for this reason);
      4. (our addition, under a finite dz_safe) the footholds of every step of w_a, the new
         waypoints, w_i (heading phi) and w_{i+1} keep to dz_safe (`footholds.FootholdRule`:
         both ways the feet may fall), as the LDA-L-RRT* edges do.
    w_{a+1}, ..., w_{i-1} are replaced by waypoints w_a + k d_safe u, u = (cos phi, sin phi),
    k = 1, 2, ... while short of w_i; so every new step is d_safe long except the last of each
    segment, which is ||w_i - w_a|| - (K - 1) d_safe in (0, d_safe]. The new waypoints and w_i
    take the heading phi (a waypoint's heading is the direction of the step onto it). With no
    such i the original step w_a -> w_{a+1} is kept. Then w_i is the next anchor, until w_l.
    """
    path = np.asarray(path, dtype=np.float64)
    n = path.shape[0]
    if n <= 2:
        return SmoothedPath(path.copy(), np.arange(n), np.zeros(max(n - 1, 0), dtype=bool))
    resolution = geometry.segment_resolution_m(height_map, segment_resolution_m)
    footholds = FootholdRule(height_map, limits) if foothold_rule_active(limits) else None
    limit = limits.dtheta_safe + HEADING_TOL_RAD
    d = limits.d_safe
    out = [path[0].copy()]
    anchors = [0]
    replaced = []
    a = 0
    theta_a = path[0, 2]
    while a < n - 1:
        chosen = None
        for i in range(n - 1, a + 1, -1):
            delta = path[i, :2] - path[a, :2]
            length = math.hypot(delta[0], delta[1])
            phi = math.atan2(delta[1], delta[0])
            after = path[i + 1, 2] if i + 1 < n else None
            if abs(wrap_angle(theta_a - path[i, 2])) > limit:
                continue
            if after is not None and abs(wrap_angle(path[i, 2] - after)) > limit:
                continue
            if abs(wrap_angle(phi - theta_a)) > limit:
                continue
            if after is not None and abs(wrap_angle(after - phi)) > limit:
                continue
            steps = max(1, math.ceil(length / d - 1e-9))
            new_xy = path[a, :2] + np.arange(1, steps)[:, None] * d * (delta / length)
            if not _polyline_ok(height_map, path[a, :2], path[i, :2], new_xy, limits.z_safe, resolution):
                continue
            if footholds is not None:
                # the anchor keeps the heading it has in the output (a replaced segment's phi)
                steps_xy = np.vstack([new_xy, path[i, :2]])
                chain = [out[-1][None], np.column_stack([steps_xy, np.full(len(steps_xy), phi)])]
                if after is not None:
                    chain.append(path[i + 1][None])
                if not np.all(footholds.path_ok(np.vstack(chain))):
                    continue
            chosen = (i, phi, new_xy)
            break
        if chosen is None:
            out.append(path[a + 1].copy())
            theta_a = path[a + 1, 2]
            a += 1
            replaced.append(False)
        else:
            i, phi, new_xy = chosen
            out.extend(np.column_stack([new_xy, np.full(len(new_xy), phi)]))
            out.append(np.array([path[i, 0], path[i, 1], phi]))
            theta_a = phi
            a = i
            replaced.append(True)
        anchors.append(len(out) - 1)
    return SmoothedPath(np.array(out), np.array(anchors), np.array(replaced, dtype=bool))


def _polyline_ok(height_map, a, b, extra, z_safe, resolution) -> bool:
    """mu_z <= z_safe (and on the map) along a -> b and at the points `extra` (k, 2)."""
    ok = segments_traversable(height_map, a[None], b[None], z_safe, resolution)[0]
    if ok and len(extra):
        ok = bool(np.all(height_map.contains(extra)) and np.all(height_map.height(extra) <= z_safe))
    return bool(ok)

