"""How reliably the MuJoCo biped turns about and walks back: the walk-back recovery's own test.

Each trial walks the full-order biped forward (a random 4 to 13 steps of a random length 0.15 to
0.5 m, turning a random -0.1 to 0.1 rad a step, from its plan's apex 0), then hands it a plan
that sets off the other way (8 steps of another random length, the turn mirrored, the stance
foot's name swapped, as the navigation loop's retrace does): the backend turns the robot about
(`sim/mujoco/reversal.py`) and walks the plan in its mirrored frame. The terrains are the
shipped `rolling` recipe's (seed 7) rescaled to the given peak-to-peak heights. Printed per terrain: the trials, those
whose forward walk ended standing (a turn-about was tried), those that walked all 8 steps back
without a fall, the largest |Delta y| of the first step after the
turn-about (the handover) and of the rest, and the wall time per trial; then the whole count,
and how many set off from within the range the navigation loop turns a robot about from
(`reversal.in_range`; the trials turn it about either way).
The trial draws come from `--seed`, so a run is repeatable.

    .venv/bin/python benchmarks/bench_turn_about.py                     # 30 trials on 0, 6, 12 cm rolling ground
    .venv/bin/python benchmarks/bench_turn_about.py --trials 60 --heights 0.0 0.2 --seed 1
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from bipednav_cli.experiment import recoveries  # noqa: E402
from bipednav_cli.experiment.walk import RobotState  # noqa: E402
from bipednav_cli.experiment.walkers import SimulatorWalker  # noqa: E402
from bipednav_cli.locomotion import LocomotionConfig, default_limits, plan_steps  # noqa: E402
from bipednav_cli.sim.mujoco import MujocoSimulator  # noqa: E402
from bipednav_cli.terrain import Terrain, synthetic  # noqa: E402

BACK_STEPS = 8


def bumps(peak_to_peak_m: float, seed: int = 7) -> Terrain:
    """The `rolling` recipe's terrain for `seed` over the paper's 20 m square, rescaled to
    `peak_to_peak_m` (0: flat)."""
    z = synthetic.make("rolling", seed)
    z = peak_to_peak_m * (z - z.min()) / max(float(np.ptp(z)), 1e-12)
    return Terrain(f"rolling{peak_to_peak_m:g}", z, synthetic.EXTENT_M)


def path_from(pose: np.ndarray, n: int, step_m: float, turn_rad: float) -> np.ndarray:
    """n apex waypoints from `pose`, `step_m` apart, the heading turning `turn_rad` a step."""
    x, y, theta = (float(v) for v in pose)
    out = [[x, y, theta]]
    for _ in range(n - 1):
        theta += turn_rad
        x, y = x + step_m * math.cos(theta), y + step_m * math.sin(theta)
        out.append([x, y, theta])
    return np.array(out)


def trial(terrain: Terrain, draw: np.random.Generator, index: int) -> tuple[bool | None, float, float, str, bool]:
    """(walked back, |Delta y| of the first step back, largest |Delta y| of the rest, failure,
    whether the robot set off from within `reversal.in_range`: the navigation loop turns it about
    only then, and this trial turns it about either way); walked back is None when the forward
    walk itself failed (no turn-about was tried)."""
    limits, loc = default_limits(), LocomotionConfig()
    heights = lambda xs, ys: terrain.height(np.stack([xs, ys], axis=-1))  # noqa: E731
    forward_m, back_m = draw.uniform(0.15, 0.5, 2)
    n_forward = int(draw.integers(4, 14))
    turn = float(draw.uniform(-0.1, 0.1))
    walker = SimulatorWalker(MujocoSimulator(), terrain, limits, index, loc, walks_backward=True)
    start = RobotState.at_start(np.zeros(3), loc)
    wp = path_from(start.pose, n_forward + 3, forward_m, turn)
    ahead = walker.walk(wp, plan_steps(wp, heights, limits=limits), n_forward, 0, start)
    if ahead.robot is None:
        return None, math.nan, math.nan, f"the forward walk failed: {ahead.failure}", False
    robot = ahead.robot
    pose = recoveries.turned(robot.pose)
    wp = path_from(pose, BACK_STEPS + 1, back_m, -turn)
    stance = recoveries.other_foot(robot.stance)
    back_plan = plan_steps(wp, heights, limits=limits, initial_apex_velocity_m_s=loc.nominal_apex_velocity_m_s,
                           first_stance=stance)
    behind = RobotState(pose, loc.nominal_apex_velocity_m_s, stance, robot.steps, footholds=robot.footholds)
    foot = walker.turn_about_foothold(back_plan)
    in_range = foot is not None and bool(np.all(np.isfinite(foot)))
    back = walker.walk(wp, back_plan, BACK_STEPS, 1, behind)
    dy = np.abs([s.lateral_deviation_m for s in back.execution.steps]) if back.execution else np.array([])
    first = float(dy[0]) if len(dy) else math.nan
    rest = float(np.nanmax(dy[1:])) if len(dy) > 1 and np.isfinite(dy[1:]).any() else math.nan
    return back.walked == BACK_STEPS and back.failure is None, first, rest, back.failure or "", in_range


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=30, help="trials per terrain")
    parser.add_argument("--heights", type=float, nargs="+", default=[0.0, 0.06, 0.12],
                        help="peak-to-peak heights of the terrains, m")
    parser.add_argument("--seed", type=int, default=0, help="seed of the trials' draws")
    args = parser.parse_args(argv)
    tried_total = ok_total = in_range_total = 0
    print(f"{'terrain':>10} {'trials':>6} {'turned':>6} {'in range':>8} {'walked back':>11} {'max |dy| first':>14} "
          f"{'max |dy| rest':>13} {'s/trial':>8}")
    for i, height in enumerate(args.heights):
        terrain = bumps(height)
        draw = np.random.default_rng([args.seed, i])
        t0 = time.perf_counter()
        results = [trial(terrain, draw, k) for k in range(args.trials)]
        wall = (time.perf_counter() - t0) / max(args.trials, 1)
        tried = [r for r in results if r[0] is not None]
        ok = sum(bool(r[0]) for r in tried)
        first = max((r[1] for r in tried if math.isfinite(r[1])), default=math.nan)
        rest = max((r[2] for r in tried if math.isfinite(r[2])), default=math.nan)
        in_range = sum(r[4] for r in tried)
        print(f"{terrain.name:>10} {args.trials:>6} {len(tried):>6} {in_range:>8} {ok:>11} {first:>14.3f} {rest:>13.3f} "
              f"{wall:>8.2f}")
        for k, r in enumerate(results):
            if not r[0]:
                print(f"{'':>10} trial {k}: {r[3]}")
        tried_total, ok_total, in_range_total = tried_total + len(tried), ok_total + ok, in_range_total + in_range
    print(f"walked back without a fall after turning about: {ok_total} of {tried_total}; "
          f"set off within reversal.in_range: {in_range_total} of {tried_total}")


if __name__ == "__main__":
    main()
