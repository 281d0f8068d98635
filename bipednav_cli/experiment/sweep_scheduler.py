"""The sweep's scheduler: which runs to submit, in which order, and when a group is decided.

Protocols (registry `PROTOCOLS`):
- "fixed": every (kernel, terrain, seed k), k = 0 .. seeds - 1, once, at the configured
  `retrain_every`.
- "paper": the paper's retraining protocol (Sec. V, Table I). Per (kernel, terrain), run the
  seeds at the cadences of `PAPER_SCHEDULE` = 40, 30, 20, 15, 10, 5 steps between retrains,
  one level after another, each level with every seed, and stop at the first level where at
  least r = min(3, seeds) runs reach the goal: that level's cadence is the one "reached" (the
  paper's "retrain every # steps"). A group that never gets there is recorded as not reached.
  Every attempt is a run with its own record.

`run_sweep` opens each group's first level, then hands every finished run to the store
(`sweep_store`) the moment it comes back from the executor and opens the group's next level
when its current one is complete and not enough. Runs already in the folder (`--resume`) are
not submitted again. Job order and records do not depend on the executor, the number of workers
or the completion order. Listeners hear the events `Scheduled`, `RunFinished` and
`GroupDecided`.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, NamedTuple

from ..records import RunRow
from ..registry import Registry
from . import sweep_store
from .sweep_worker import RunJob, RunOutput, execute_run

if TYPE_CHECKING:
    from .sweep import Sweep

PAPER_SCHEDULE = (40, 30, 20, 15, 10, 5)
"""Steps between retrains tried by the paper protocol, in order (more frequent each level)."""
REQUIRED_SUCCESSES = 3
"""Runs that must reach the goal at one cadence (the paper's "three successful runs")."""


@dataclasses.dataclass(frozen=True)
class SweepProtocol:
    """How a (kernel, terrain) group walks its cadence levels."""

    name: str
    description: str
    adaptive: bool
    """True: levels from the schedule until one has enough successes (run ids carry __r<cadence>);
    False: one level at the configured retrain_every."""


PROTOCOLS: Registry[SweepProtocol] = Registry("protocol")
PROTOCOLS.register("fixed", SweepProtocol("fixed", "each (kernel, terrain, seed) once at the configured retrain_every", False))
PROTOCOLS.register("paper", SweepProtocol("paper", "retrain more often, level by level, until three runs reach the goal", True))


class GroupOutcome(NamedTuple):
    """The decision of one (kernel, terrain) group: one row of cadences.csv."""

    kernel: str
    terrain: str
    varied: str
    protocol: str
    reached: bool
    retrain_every_steps: int
    successes: int
    runs_at_cadence: int
    required_successes: int
    levels_tried: int
    attempts: int


@dataclasses.dataclass(frozen=True)
class Scheduled:
    """Event: the sweep now knows `total` runs, `done` of them finished (the resumed ones reported
    so far: each comes after it as its own `RunFinished`)."""

    total: int
    done: int


@dataclasses.dataclass(frozen=True)
class RunFinished:
    """Event: run `run_id` ended and is on disk (`resumed`: found on disk from an earlier sweep)."""

    run_id: str
    row: dict[str, Any]
    done: int
    total: int
    resumed: bool = False


@dataclasses.dataclass(frozen=True)
class GroupDecided:
    """Event: a (kernel, terrain) group is done."""

    outcome: GroupOutcome


class SweepSummary(NamedTuple):
    """What a sweep did."""

    out_dir: Path
    total: int
    ran: int
    """Runs executed by this call (resumed ones excluded)."""
    resumed: int
    reached_goal: int
    errors: int
    groups: list[GroupOutcome]


Group = tuple[str, str, int]
"""A (kernel, terrain, variant index) triple."""


class _Scheduler:
    """The state of one `run_sweep` call: the rows so far, each group's level and waiting runs."""

    def __init__(self, sweep: Sweep, out_dir: Path, executor, done_rows: dict[str, dict[str, Any]],
                 emit: Callable[[Any], None], job_fn: Callable[[RunJob], RunOutput]) -> None:
        self.sweep, self.out_dir, self.executor, self.done_rows = sweep, out_dir, executor, done_rows
        self.emit, self.job_fn = emit, job_fn
        spec = sweep.spec
        self.rows: dict[str, dict[str, Any]] = {}
        self.order: dict[str, tuple[int, ...]] = {}
        self.group_of: dict[str, Group] = {}
        self.varied_of: dict[str, str] = {}
        self.level: dict[Group, int] = {(k, t, v): 0 for k in spec.kernels for t in spec.terrains
                                        for v in range(len(sweep.variants))}
        self.waiting: dict[Group, set[str]] = {g: set() for g in self.level}
        self.attempts = {g: 0 for g in self.level}
        self.outcomes: dict[Group, GroupOutcome] = {}
        self.counts = {"total": 0, "done": 0, "ran": 0, "resumed": 0}
        self.resumed_unheard: list[str] = []
        """Runs found on disk that `announce` has not reported yet."""

    def save_runs(self) -> None:
        ordered = sorted(self.rows, key=self.order.__getitem__)
        sweep_store.write_runs(self.out_dir, [self.rows[r] for r in ordered])

    def save_cadences(self) -> None:
        decided = [self.outcomes[g] for g in self.level if g in self.outcomes]
        sweep_store.write_cadences(self.out_dir, [o._asdict() for o in decided])

    def decide(self, g: Group) -> bool:
        """Close the group's current level; True if the group is done."""
        sweep, spec = self.sweep, self.sweep.spec
        k, t, v = g
        lv = self.level[g]
        ids = [sweep.job(k, t, s, lv, v).run_id for s in range(spec.seeds)]
        successes = sum(1 for r in ids if RunRow.from_csv(self.rows[r]).reached_goal)
        enough = successes >= sweep.required_successes
        if sweep.protocol.adaptive and not enough and lv + 1 < len(sweep.cadences):
            self.level[g] = lv + 1
            return False
        self.outcomes[g] = GroupOutcome(k, sweep.terrains[t].name, sweep.job(k, t, 0, lv, v).varied, sweep.protocol.name, enough, sweep.cadences[lv], successes, len(ids),
                                        sweep.required_successes, lv + 1, self.attempts[g])
        self.save_cadences()
        self.emit(GroupDecided(self.outcomes[g]))
        return True

    def start_level(self, g: Group) -> None:
        """Submit the group's current level (its runs not on disk yet), moving on while a level
        is complete from disk alone and not enough."""
        sweep, spec, counts = self.sweep, self.sweep.spec, self.counts
        k, t, v = g
        ki, ti = spec.kernels.index(k), spec.terrains.index(t)
        while True:
            lv = self.level[g]
            jobs = [sweep.job(k, t, s, lv, v) for s in range(spec.seeds)]
            resumed = []
            for j in jobs:
                self.order[j.run_id] = (ki, ti, v, lv, j.seed)
                self.group_of[j.run_id] = g
                self.varied_of[j.run_id] = j.varied
                self.attempts[g] += 1
                if j.run_id in self.done_rows:
                    self.rows[j.run_id] = self.done_rows[j.run_id]
                    resumed.append(j.run_id)
                else:
                    self.waiting[g].add(j.run_id)
                    self.executor.submit(self.job_fn, j)
            counts["total"] += len(jobs)
            if resumed:
                self.save_runs()
            self.resumed_unheard += resumed
            if self.waiting[g] or self.decide(g):
                return

    def announce(self) -> None:
        """Tell `on_event` the runs scheduled so far (`Scheduled`), then each run found on disk
        since the last call, one `RunFinished` at a time: called once every group has its first
        level, so that the first line already has the fixed protocol's whole total."""
        counts = self.counts
        self.emit(Scheduled(counts["total"], counts["done"]))
        heard, self.resumed_unheard = self.resumed_unheard, []
        for r in heard:
            counts["done"] += 1
            counts["resumed"] += 1
            self.emit(RunFinished(r, self.rows[r], counts["done"], counts["total"], resumed=True))

    def finish(self, output: RunOutput) -> None:
        """Publish a run that came back, then decide its group if its level is complete."""
        counts = self.counts
        row = {"run_id": output.run_id, "protocol": self.sweep.protocol.name,
               "varied": self.varied_of[output.run_id], **output.row}
        sweep_store.publish_run(self.out_dir, output, row)
        self.rows[output.run_id] = row
        self.save_runs()
        counts["done"] += 1
        counts["ran"] += 1
        self.emit(RunFinished(output.run_id, row, counts["done"], counts["total"]))
        g = self.group_of[output.run_id]
        self.waiting[g].discard(output.run_id)
        if not self.waiting[g] and not self.decide(g):
            self.start_level(g)
            self.announce()

    def summary(self) -> SweepSummary:
        final = [RunRow.from_csv(r) for r in self.rows.values()]
        return SweepSummary(self.out_dir, self.counts["total"], self.counts["ran"], self.counts["resumed"],
                            sum(1 for r in final if r.reached_goal), sum(1 for r in final if r.raised),
                            [self.outcomes[g] for g in self.level if g in self.outcomes])


def run_sweep(sweep: Sweep, out_dir: Path, executor, done_rows: dict[str, dict[str, Any]], *,
              on_event: Callable[[Any], None] | None = None,
              job_fn: Callable[[RunJob], RunOutput] = execute_run) -> SweepSummary:
    """Run every missing job of `sweep` on `executor`, recording each as it ends (module docstring).

    `done_rows` are the runs already in `out_dir` (`sweep_store.open_sweep`); they are reported
    as resumed and not run again. `on_event` hears `Scheduled`, `RunFinished` and
    `GroupDecided`; an exception it raises (a KeyboardInterrupt) stops the sweep with every
    finished run on disk.
    """
    out_dir = Path(out_dir)
    state = _Scheduler(sweep, out_dir, executor, done_rows, on_event or (lambda event: None), job_fn)
    sweep_store.write_manifest(sweep, out_dir)
    for g in state.level:
        state.start_level(g)
    state.announce()
    while executor.pending():
        _, output = executor.next_done()
        state.finish(output)
    return state.summary()
