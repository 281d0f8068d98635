"""Hand-made sweep folders for the report's page and comparison tests: runs.csv, sweep.json,
and per run an epochs.csv and a run.png, with numbers known in advance."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

KERNELS = ("ak", "rbf")
TERRAINS = ("a", "b")
SEEDS = (0, 1, 2)


def run_row(kernel: str, terrain: str, seed: int, *, steps: int, ok: bool = True, outcome: str | None = None,
            varied: str = "") -> dict:
    """One runs.csv row; a run that did not reach the goal ends `outcome` (default cornered)."""
    suffix = f"__{varied.replace('=', '-')}" if varied else ""
    return {"run_id": f"{kernel}__{terrain}__seed{seed}{suffix}", "protocol": "fixed", "varied": varied,
            "kernel": kernel, "terrain": terrain, "seed": seed, "backend": "pipm", "reached_goal": ok,
            "outcome": "reached" if ok else (outcome or "cornered"),
            "reason": "reached the goal" if ok else "no walkable plan", "steps": steps,
            "total_time_s": 10.0 + steps / 10, "retrain_every_steps": 20, "path_error_m2": 1e-4 * (1 + seed),
            "path_error_mean_abs_m": 0.01, "path_std_m": 0.02, "env_error_sum_m": 40.0 + steps / 10,
            "env_error_mean_m": (40.0 + steps / 10) / 2500, "env_std_m": 0.03, "fit_time_s": 1.0,
            "predict_time_s": 0.1, "epochs": 3, "mean_abs_deviation_m": 0.0}


def default_rows() -> list[dict]:
    """12 runs, steps out of order; ak/b/seed2 cornered and rbf/a/seed1 stepped on untraversable ground."""
    steps = iter([150, 90, 210, 120, 300, 80, 170, 60, 250, 110, 95, 140])
    rows = []
    for kernel in KERNELS:
        for terrain in TERRAINS:
            for seed in SEEDS:
                rows.append(run_row(kernel, terrain, seed, steps=next(steps)))
    rows[5] = {**rows[5], "reached_goal": False, "outcome": "cornered", "reason": "no walkable plan"}
    rows[7] = {**rows[7], "reached_goal": False, "outcome": "unsafe_untraversable", "reason": "stepped on 0.16 m"}
    return rows


def write_png(path: Path, shade: int) -> None:
    """A small picture with something drawn on it."""
    from PIL import Image, ImageDraw

    im = Image.new("RGB", (320, 90), (255, 255, 255))
    draw = ImageDraw.Draw(im)
    draw.rectangle((10, 10, 10 + shade % 300, 80), fill=(shade % 256, 80, 160))
    im.save(path)


def make_sweep(folder: Path, rows: list[dict] | None = None, *, figures: bool = True) -> Path:
    """A sweep folder of `rows` (default `default_rows`) with sweep.json, epochs.csv and run.png."""
    rows = default_rows() if rows is None else rows
    folder.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).to_csv(folder / "runs.csv", index=False)
    manifest = {"version": 1, "arguments": {"kernels": sorted({r["kernel"] for r in rows}),
                                            "terrains": {t: "0" for t in dict.fromkeys(r["terrain"] for r in rows)},
                                            "seeds": 3, "protocol": "fixed", "cadences": [20], "overrides": [],
                                            "vary": []},
                "config_file": None, "versions": {"python": "3.11", "bipednav": "0.1.0"},
                "git_revision": "0123abcd", "host": {"name": "testhost", "cpu_count": 2}}
    (folder / "sweep.json").write_text(json.dumps(manifest))
    for i, r in enumerate(rows):
        d = folder / "runs" / r["run_id"]
        d.mkdir(parents=True, exist_ok=True)
        pd.DataFrame({"epoch": range(3), "env_error_mean_m": np.arange(3) * 0.01 + 0.02, "env_std_m": 0.03,
                      "predict_time_s": 0.1, "fit_time_s": 1.0}).to_csv(d / "epochs.csv", index=False)
        if figures:
            write_png(d / "run.png", 40 + 20 * i)
    return folder
