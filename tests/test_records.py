"""records: the run row's one parser, from runs.csv text and from row.json values alike."""

from __future__ import annotations

import csv
import io
import json
import math

import pytest

from bipednav_cli.records import (
    RUN_COLUMNS,
    SUMMARY_COLUMNS,
    RecordError,
    RunRow,
    parse_bool,
    summary_row,
)


def _row(**changes):
    row = {"run_id": "ak__hills__seed1", "protocol": "paper", "varied": "traversability.kappa=1", "kernel": "ak", "terrain": "hills", "seed": 1,
           "backend": "pipm", "reached_goal": True, "outcome": "reached", "reason": "reached", "steps": 638, "total_time_s": 0.1 + 0.2,
           "retrain_every_steps": 20, "path_error_m2": 2.0357e-4, "path_error_mean_abs_m": 1 / 3,
           "path_std_m": 0.0258, "env_error_sum_m": 52.6, "env_error_mean_m": 52.6 / 2500,
           "env_std_m": math.nan, "fit_time_s": 1e-9, "predict_time_s": 12345.678901234567, "epochs": 7,
           "mean_abs_deviation_m": None}
    row.update(changes)
    return row


def _through_csv(row: dict) -> dict[str, str]:
    """`row` as the sweep writes it to runs.csv and csv.DictReader reads it back (all text)."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(RUN_COLUMNS), lineterminator="\n")
    writer.writeheader()
    writer.writerow(row)
    return next(csv.DictReader(io.StringIO(buf.getvalue())))


def test_a_row_reads_the_same_from_runs_csv_and_from_row_json():
    row = _row()
    from_text = RunRow.from_csv(_through_csv(row))
    from_json = RunRow.from_csv(json.loads(json.dumps(row)))
    for column in RUN_COLUMNS:
        a, b, want = getattr(from_text, column), getattr(from_json, column), row[column]
        if column in ("env_std_m", "mean_abs_deviation_m"):  # NaN and None: a float column's missing value
            assert math.isnan(a) and math.isnan(b), column
        else:
            # Floats come back exactly: csv writes repr, the shortest text that round-trips.
            assert a == b == want and type(a) is type(b) is type(want), column
    assert tuple(from_text.as_dict()) == RUN_COLUMNS


def test_a_failed_run_has_missing_numbers_and_counts_as_raised():
    row = {c: None for c in SUMMARY_COLUMNS}
    row.update(kernel="rbf", terrain="hills", seed=0, reached_goal=False, reason="error: RuntimeError: boom",
               retrain_every_steps=10)
    run = RunRow.from_csv(_through_csv({"run_id": "x", "protocol": "fixed", **row}))
    assert run.raised and not run.reached_goal and run.steps is None and run.epochs is None
    assert math.isnan(run.env_error_sum_m) and run.retrain_every_steps == 10 and run.backend is None
    assert not RunRow.from_csv(_through_csv(_row())).raised


@pytest.mark.parametrize("value, expected", [
    (True, True), ("True", True), (" true ", True), ("TRUE", True),
    (False, False), ("False", False), ("", False), (None, False), (math.nan, False), ("yes", False), (1, False),
])
def test_parse_bool(value, expected):
    assert parse_bool(value) is expected


def test_integers_written_as_floats_are_the_same_integer():
    run = RunRow.from_csv({"kernel": "ak", "terrain": "a", "reached_goal": "False", "steps": "638.0", "seed": " 2 "})
    assert run.steps == 638 and type(run.steps) is int and run.seed == 2


@pytest.mark.parametrize("row, message", [
    ({"kernel": "ak", "reached_goal": "True"}, "no terrain column"),
    ({"kernel": "", "terrain": "a", "reached_goal": "True"}, "a row without a kernel"),
    (_row(steps="lots"), "column steps: 'lots' is not an integer"),
    (_row(seed="1.5"), "column seed: '1.5' is not an integer"),
    (_row(env_error_sum_m="x1"), "column env_error_sum_m: 'x1' is not a number"),
])
def test_a_malformed_row_is_a_one_line_error(row, message):
    with pytest.raises(RecordError) as exc:
        RunRow.from_csv(row)
    assert str(exc.value) == message


def test_summary_row_flattens_a_run_record_in_column_order():
    record = {
        "outcome": {"reached_goal": True, "category": "reached", "reason": "reached"}, "kernel": "nn", "backend": "pipm",
        "terrain": {"name": "ridge"}, "seed": 3, "steps": 40, "total_time_s": 9.5,
        "metrics": {"retrain_every_steps": 15, "path_error_m2": 1e-4, "path_error_mean_abs_m": 0.01,
                    "path_std_m": 0.02, "env_error_sum_m": 50.0, "env_error_mean_m": 0.02, "env_std_m": 0.03,
                    "epochs": 4, "mean_abs_deviation_m": 0.001},
        "timings": {"fit_s": 1.5, "predict_s": 0.25},
    }
    row = summary_row(record)
    assert tuple(row) == SUMMARY_COLUMNS
    assert (row["terrain"], row["fit_time_s"], row["predict_time_s"], row["epochs"]) == ("ridge", 1.5, 0.25, 4)


def test_provenance_names_the_processor(tmp_path, monkeypatch):
    from bipednav_cli import provenance

    host = provenance.provenance()["host"]
    assert set(host) == {"name", "machine", "cpu", "cpu_count", "jax_device"} and isinstance(host["cpu"], str)
    import jax

    assert host["jax_device"] == ("cpu" if jax.devices()[0].platform == "cpu" else host["jax_device"])
    assert provenance.jax_device() is not None
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text("processor\t: 0\nmodel name\t: Test CPU 9000\nflags\t\t: fpu\n")
    real_path = provenance.Path
    monkeypatch.setattr(provenance, "Path", lambda p: cpuinfo if p == "/proc/cpuinfo" else real_path(p))
    assert provenance.cpu_model() == "Test CPU 9000"
    monkeypatch.setattr(provenance, "Path", lambda p: tmp_path / "missing")
    monkeypatch.setattr(provenance.platform, "processor", lambda: "fallback")
    assert provenance.cpu_model() == "fallback"


def test_an_outcome_description_does_not_repeat_its_name():
    from bipednav_cli.report.outcomes import outcome_legend

    from bipednav_cli.records import OUTCOMES

    for name, text in OUTCOMES.items():
        assert not text.lower().startswith(name.replace("_", " ") + ":"), name
    assert "cornered: no way ahead on the map in force" in outcome_legend()
    assert "cornered: cornered" not in outcome_legend()
