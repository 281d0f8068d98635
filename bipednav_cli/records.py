"""The records a sweep writes and a report reads: file names, run columns and the typed run row.

A sweep folder DIR (`bipednav benchmark --out DIR`) holds `sweep.json` (`MANIFEST`),
`runs.csv` (`RUNS_CSV`, columns `RUN_COLUMNS`), `cadences.csv` (`CADENCES_CSV`, columns
`CADENCE_COLUMNS`), the report's `fig9.png` (`FIG9_PNG`) and `runs/` (`RUNS_DIR`) with one
folder per run: `run.json` (`RUN_JSON`), `epochs.csv` (`EPOCHS_CSV`), `run.png` (`RUN_PNG`) and
`row.json` (`ROW_JSON`, the run's row of runs.csv). The experiment package writes these and the
report reads them; both take the names from here, so neither imports the other.

A row travels as a plain dict (what csv and json write); `RunRow.from_csv` is the one place
that turns one, from runs.csv (text) or row.json (JSON values), into typed fields.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import typing
from typing import Any, Mapping

from .errors import BipednavError

MANIFEST = "sweep.json"
RUNS_CSV = "runs.csv"
CADENCES_CSV = "cadences.csv"
FIG9_PNG = "fig9.png"
RUNS_DIR = "runs"
RUN_JSON = "run.json"
EPOCHS_CSV = "epochs.csv"
RUN_PNG = "run.png"
ROW_JSON = "row.json"

OUTCOMES = {
    "reached": "reached the goal",
    "unsafe_untraversable": "stepped on untraversable ground",
    "unsafe_fell": "fell",
    "cornered": "no way ahead on the map in force",
    "planner_timeout": "a planner ran out of budget",
    "budget_spent": "the step or epoch budget ran out",
    "no_route": "no safe route on the true map",
    "invalid_start_goal": "invalid start or goal",
    "error": "raised an error",
    "other": "another failure",
}
"""The one category of a run's end (`outcome` in runs.csv and run.json), with its description."""

UNSAFE_OUTCOMES = ("unsafe_untraversable", "unsafe_fell")
"""The ends a safe navigation planner promises never to reach; every other failure is a safe stop."""

SUMMARY_COLUMNS = (
    "kernel", "terrain", "seed", "backend", "reached_goal", "outcome", "reason", "steps", "total_time_s",
    "retrain_every_steps", "path_error_m2", "path_error_mean_abs_m", "path_std_m", "env_error_sum_m",
    "env_error_mean_m", "env_std_m", "fit_time_s", "predict_time_s", "epochs", "mean_abs_deviation_m",
)
"""Columns of one run's CSV row, units in the names."""

RUN_COLUMNS = ("run_id", "protocol", "varied", *SUMMARY_COLUMNS)
"""Columns of runs.csv: the sweep's run id, protocol and the values of its `--vary` keys
("key=value;key=value", '' without), then `SUMMARY_COLUMNS`."""

CADENCE_COLUMNS = ("kernel", "terrain", "varied", "protocol", "reached", "retrain_every_steps", "successes",
                   "runs_at_cadence", "required_successes", "levels_tried", "attempts")
"""cadences.csv: `retrain_every_steps` is the cadence reached (paper, when `reached`), the last
one tried (paper, not reached) or the configured one (fixed); `successes` and
`runs_at_cadence` count that level's runs; `attempts` every run of the group."""

ERROR_PREFIX = "error:"
"""A run that raised has a reason "error: <type>: <message>"."""

_MISSING = frozenset({"", "nan", "none", "null", "na", "n/a"})
"""Text that means "no value" in a numeric column (csv writes None as "", float NaN as "nan")."""


class RecordError(BipednavError):
    """A run row that cannot be read: a required column missing or a malformed number."""


def summary_row(record: dict[str, Any]) -> dict[str, Any]:
    """One flat row (`SUMMARY_COLUMNS`) of a run record (run.json, `episode.episode_record`)."""
    m, t = record["metrics"], record["timings"]
    return {
        "kernel": record["kernel"], "terrain": record["terrain"]["name"], "seed": record["seed"],
        "backend": record["backend"], "reached_goal": record["outcome"]["reached_goal"],
        "outcome": record["outcome"]["category"], "reason": record["outcome"]["reason"], "steps": record["steps"], "total_time_s": record["total_time_s"],
        "retrain_every_steps": m["retrain_every_steps"], "path_error_m2": m["path_error_m2"],
        "path_error_mean_abs_m": m["path_error_mean_abs_m"], "path_std_m": m["path_std_m"],
        "env_error_sum_m": m["env_error_sum_m"], "env_error_mean_m": m["env_error_mean_m"],
        "env_std_m": m["env_std_m"], "fit_time_s": t["fit_s"], "predict_time_s": t["predict_s"],
        "epochs": m["epochs"], "mean_abs_deviation_m": m["mean_abs_deviation_m"],
    }


def parse_bool(value: Any) -> bool:
    """True for True and for the text "true" in any case and padding; False for anything else.

    csv writes a bool as "True" / "False"; a missing value (None, "", NaN) is False, as a run
    without a verdict did not reach the goal."""
    return value is True or str(value).strip().lower() == "true"


def _missing(value: Any) -> bool:
    if value is None:
        return True
    if isinstance(value, float):
        return math.isnan(value)
    return isinstance(value, str) and value.strip().lower() in _MISSING


def _parse_float(column: str, value: Any) -> float:
    if _missing(value):
        return math.nan
    try:
        return float(value)
    except (TypeError, ValueError):
        raise RecordError(f"column {column}: {value!r} is not a number") from None


def _parse_int(column: str, value: Any) -> int | None:
    if _missing(value):
        return None
    if isinstance(value, bool):
        raise RecordError(f"column {column}: {value!r} is not an integer")
    if isinstance(value, int):
        return value
    try:
        return int(str(value).strip())
    except ValueError:
        pass
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise RecordError(f"column {column}: {value!r} is not an integer") from None
    # A table rewritten by a spreadsheet or pandas may carry 20 as "20.0": the same integer.
    if math.isfinite(number) and number.is_integer():
        return int(number)
    raise RecordError(f"column {column}: {value!r} is not an integer")


def _parse_text(column: str, value: Any) -> str | None:
    return None if value is None or value == "" or (isinstance(value, float) and math.isnan(value)) else str(value)


def _parse_flag(column: str, value: Any) -> bool:
    return parse_bool(value)


@dataclasses.dataclass(frozen=True)
class RunRow:
    """One run's row of runs.csv, typed. Missing numbers are None (integers) or NaN (floats)."""

    kernel: str
    terrain: str
    reached_goal: bool
    run_id: str | None = None
    protocol: str | None = None
    varied: str | None = None
    """The run's values of the sweep's `--vary` keys, "key=value;key=value" ('' or None without)."""
    seed: int | None = None
    backend: str | None = None
    outcome: str | None = None
    """A key of `OUTCOMES`; None in records written before the categories existed."""
    reason: str | None = None
    steps: int | None = None
    total_time_s: float = math.nan
    retrain_every_steps: int | None = None
    path_error_m2: float = math.nan
    path_error_mean_abs_m: float = math.nan
    path_std_m: float = math.nan
    env_error_sum_m: float = math.nan
    env_error_mean_m: float = math.nan
    env_std_m: float = math.nan
    fit_time_s: float = math.nan
    predict_time_s: float = math.nan
    epochs: int | None = None
    mean_abs_deviation_m: float = math.nan

    @property
    def unsafe(self) -> bool:
        """The run ended on an unsafe step (`UNSAFE_OUTCOMES`)."""
        return self.outcome in UNSAFE_OUTCOMES

    @property
    def raised(self) -> bool:
        """True for a run that raised (its reason starts with "error:")."""
        return (self.reason or "").startswith(ERROR_PREFIX)

    @classmethod
    def from_csv(cls, row: Mapping[str, Any]) -> RunRow:
        """The typed row of `row`: a csv.DictReader row of runs.csv (text) or a row.json (JSON values).

        `kernel`, `terrain` and `reached_goal` are required (`RecordError` if absent); every
        other column may be missing or empty. Booleans go through `parse_bool`; integers accept
        "20" and "20.0"; a number that does not parse raises `RecordError`. Columns that are not
        `RUN_COLUMNS` are ignored."""
        absent = [c for c in ("kernel", "terrain", "reached_goal") if c not in row]
        if absent:
            raise RecordError(f"no {', '.join(absent)} column")
        values = {name: parse(name, row[name]) for name, parse in _field_parsers().items() if name in row}
        for name in ("kernel", "terrain"):
            if values[name] is None:
                raise RecordError(f"a row without a {name}")
        return cls(**values)

    def as_dict(self) -> dict[str, Any]:
        """The row as {column: value}, in `RUN_COLUMNS` order."""
        return {c: getattr(self, c) for c in RUN_COLUMNS}


@functools.cache
def _field_parsers() -> dict[str, Any]:
    # The parser of each field follows its annotation, so a new column needs its type only.
    by_type = {bool: _parse_flag, float: _parse_float, int | None: _parse_int, str: _parse_text,
               str | None: _parse_text}
    return {name: by_type[hint] for name, hint in typing.get_type_hints(RunRow).items()}
