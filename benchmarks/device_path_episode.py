"""One `bipednav` command with the GP's GPU/TPU linear algebra (`gp/device_linalg.py`) on the CPU.

Without an accelerator at hand, this is how the programs a GPU would run are tried end to end:
`linalg.HOST_PLATFORMS` is emptied, so every GP program lowers the XLA-native twins of the LAPACK
host calls, and the command runs as usual. Both compilation caches are switched off for the
process (`BIPEDNAV_JAX_CACHE=off`), so nothing it compiles is kept for a normal run to load.
The numbers agree with a normal run's to rounding, not bit for bit, and the CPU runs XLA's own
Cholesky and triangular solves, which are several times slower here than LAPACK through the
host calls: time it on a GPU, not here. One process only: `benchmark` is refused, since its
workers would import the GP afresh and call LAPACK.

    .venv/bin/python benchmarks/device_path_episode.py simulate --terrain N24W102 --kernel ak --out runs/device-ak
"""

from __future__ import annotations

import os
import sys


def main() -> None:
    if sys.argv[1:2] == ["benchmark"]:
        sys.exit("device_path_episode.py: benchmark's workers would import the GP afresh, with LAPACK; "
                 "run simulate, plan or map")
    os.environ["BIPEDNAV_JAX_CACHE"] = "off"
    os.environ.pop("JAX_COMPILATION_CACHE_DIR", None)
    from bipednav_cli.gp import linalg

    linalg.HOST_PLATFORMS = ()
    from bipednav_cli.commands.app import main as bipednav

    bipednav(sys.argv[1:])


if __name__ == "__main__":
    main()
