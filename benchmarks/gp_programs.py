"""Fingerprints of the GP's compiled programs on this machine, to tell whether a change to the GP
core changes what XLA compiles (and so, possibly, the records) or only how it is written.

For each kernel (rbf, nn, ak) it compiles, on a small padded problem, the Adam fit, the L-BFGS
fit, the exact conditioning and prediction and the NN local prediction's batched solve, and
prints a sha256 of each optimized HLO text with its metadata (source locations, stack frames)
dropped and its instruction names numbered in order of appearance. Two revisions whose
fingerprints agree run the same instructions, so they compute the same numbers bit for bit.

    .venv/bin/python benchmarks/gp_programs.py --json before.json      # on one revision
    .venv/bin/python benchmarks/gp_programs.py --against before.json   # on the other: same / DIFFERS

Exit status 1 when `--against` finds a program that differs.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import re
import sys
from pathlib import Path

KERNELS = ("rbf", "nn", "ak")


def canonical(hlo_text: str) -> str:
    """The optimized HLO text without metadata and the module's name, its `%names` renumbered by
    first appearance."""
    text = re.sub(r", metadata=\{[^}]*\}", "", hlo_text)
    text = re.sub(r"^HloModule [^,\s]+", "HloModule m", text)
    lines = [ln for ln in text.splitlines()
             if not re.match(r"^(\d+ |FileNames|FunctionNames|FileLocations|StackFrames)", ln)]
    names: dict[str, str] = {}
    return re.sub(r"%[\w.\-]+", lambda m: names.setdefault(m.group(0), f"%v{len(names)}"), "\n".join(lines))


def fingerprints() -> dict[str, str]:
    """{program: sha256 of its `canonical` HLO}, for every kernel's GP programs."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from bipednav_cli.gp.config import GPConfig
    from bipednav_cli.gp.exact import condition, predict
    from bipednav_cli.gp.fit import fit, fit_lbfgs
    from bipednav_cli.gp.local import _predict_batched
    from bipednav_cli.gp.model import pad_data
    from bipednav_cli.gp.regressor import TerrainGP

    jax.config.update("jax_enable_x64", True)
    rng = np.random.default_rng(0)
    X = rng.uniform(-1.0, 1.0, (50, 2))
    data = pad_data(X, np.sin(3.0 * X[:, 0]), 64)
    Xq = jnp.asarray(X[:16])
    Xn, yn = jnp.asarray(rng.uniform(-1.0, 1.0, (4, 10, 2))), jnp.asarray(rng.normal(size=(4, 10)))
    Xqb = jnp.asarray(rng.uniform(-1.0, 1.0, (4, 5, 2)))
    condition_jit = jax.jit(condition)
    predict_jit = jax.jit(predict, static_argnames=("include_noise",))
    out = {}
    for kernel in KERNELS:
        model = TerrainGP(GPConfig(kernel=kernel), (-1.0, 1.0, -1.0, 1.0), 0).model
        post = condition_jit(model, data)
        programs = {
            "fit": (jax.jit(fit, static_argnames=("iterations",)), (model, data, None), {"iterations": 3}),
            "fit_lbfgs": (fit_lbfgs, (model, data, None), {"max_iterations": 3}),
            "condition": (condition_jit, (model, data), {}),
            "predict": (predict_jit, (model, data, post, Xq), {"include_noise": False}),
            "predict_local": (_predict_batched, (model, Xn, yn, Xqb), {}),
        }
        for name, (fn, args, static) in programs.items():
            text = canonical(fn.lower(*args, **static).compile().as_text())
            out[f"{kernel}/{name}"] = hashlib.sha256(text.encode()).hexdigest()
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--json", type=Path, help="write the fingerprints to this file")
    p.add_argument("--against", type=Path, help="compare with fingerprints written earlier")
    args = p.parse_args(argv)
    prints = fingerprints()
    earlier = json.loads(args.against.read_text()) if args.against else None
    differs = 0
    for name, digest in prints.items():
        verdict = ""
        if earlier is not None:
            same = earlier.get(name) == digest
            differs += not same
            verdict = "  same" if same else "  DIFFERS"
        print(f"{name:<22} {digest[:16]}{verdict}")
    if args.json:
        args.json.write_text(json.dumps(prints, indent=1) + "\n")
    if earlier is not None:
        print(f"{len(prints) - differs} of {len(prints)} programs the same as in {args.against}")
    return 1 if differs else 0


if __name__ == "__main__":
    sys.exit(main())
