"""LDA-L-RRT*'s search compiled (numba) for grid maps: the iterations of `search.solve` under
the `local_steering.LocalSteering` rule, in one loop with no Python in it.

The rule and the RRT* iteration are the ones those modules define; the kernels (`local_extend`,
`local_grow`) evaluate them in the same order of operations on the same floats, so a query
gives the same tree, path, iteration count and collision-check count as the NumPy search
(`tests/test_planning_local_search.py` holds the two equal). It applies where every look-up the
rule makes has a compiled form (`compiled_loop`): validity and the heights along edges on the
map's `grid_lookup`, footholds on a plain bilinear foothold map (`footholds.FootholdRule.grid`),
path-length cost. `compiled_tree.CompiledLoop` runs it between checks of the budgets.

One iteration, as in `search`:
  1. x_rand (`compiled_tree.draw_target`);
  2. extend (`LocalSteering.extend`): the nearest vertex's candidate or bounded turn, then the
     other vertices facing x_rand in order of distance, in chunks of 8 and 64 and the rest (a
     chunk's states are all checked, its valid states' edges all counted, as the NumPy rule
     counts them), then the fallback from the nearest childless vertex;
  3. choose-parent among the vertices within d_safe (1 + 1e-12) whose edge to the new state is
     d_safe (1 - step_length_tol) to d_safe long and turns by at most dtheta_safe, cheapest
     first, lazily checked;
  4. rewire the near vertices through the new one where cheaper, keeping their children's
     headings and footholds valid; the subtree costs follow.

The nearest vertex is the arg-min of the distances ||x_rand - v||_2 (libm's hypot, the lowest
index first); where the runner-up is within 1e-9 (relative) of it, the NumPy rule asks its KD
tree (`tree.NearestNeighbors`), and so does this loop, through `compiled_tree.TieBreaker`. Such
near-ties are vertices at the same position, which the bounded turn and the fallback make.

Where a cheaper test decides a comparison the same way, it comes first: squared distances
before hypot, and a vertex whose heading is far off the direction to x_rand is passed over
before its arc tangent is taken (`local_extend`).
"""

from __future__ import annotations

import math

import numpy as np

from . import grid_kernels
from .compiled_tree import CompiledLoop
from .local_extend import CompiledRule, Grid
from .local_grow import grow


def compiled_loop(rule) -> CompiledLoop | None:
    """The compiled search of a `LocalSteering` (its parameters, the validity `GridLookup` and
    the foothold grid for `local_grow.grow`), or None where some look-up the rule makes has no
    compiled form (a map without a `grid_lookup`, footholds on a map that is not a plain
    bilinear grid)."""
    lookup = grid_kernels.lookup_of(rule.height_map)
    if lookup is None:
        return None
    if rule.footholds is not None:
        if rule.footholds.grid is None:
            return None
        grid = Grid(*rule.footholds.grid)
    else:
        unused = np.zeros((2, 2))
        unused.flags.writeable = False  # the type of a map's nodes, so no second compilation
        grid = Grid(unused, 0.0, 1.0, 0.0, 1.0)
    k_max = max(1, math.ceil(rule.near_radius_m / rule.resolution_m)) + 1
    fractions = np.zeros((k_max + 1, k_max + 1))
    for k in range(1, k_max + 1):
        fractions[k, : k + 1] = np.linspace(0.0, 1.0, k + 1)
    limits = rule.limits
    foot = rule.footholds
    params = CompiledRule(
        d_safe=float(rule.d_safe), dtheta=float(rule.dtheta), dtheta_safe=float(limits.dtheta_safe),
        near_min_m=float(rule.near_min_m), near_radius_m=float(rule.near_radius_m),
        heading_prefilter=float(rule.heading_prefilter), bounded_turn=bool(rule.bounded_turn),
        z_safe=float(limits.z_safe), check_edges=bool(rule.check_edges),
        edge_samples=-1 if rule.edge_samples is None else int(rule.edge_samples),
        resolution_m=float(rule.resolution_m), fractions=fractions, footholds=foot is not None,
        dz_safe=float(foot.dz_safe) if foot else math.inf, offset_m=float(foot.offset_m) if foot else 0.0,
        radius_m=float(foot.radius_m) if foot else 0.0,
    )
    return CompiledLoop(grow, (params, lookup, grid), 3)


