"""Suite-wide setup: JAX in float64, as the `bipednav` entry point runs it.

Called when pytest imports this file, before it imports any test module: several test modules
build JAX arrays at import (and jit compiles keyed on the dtype), so a session fixture would be
too late for them. The persistent compilation cache the command line uses points at a
folder made for the session.
"""

import atexit
import os
import shutil
import tempfile

from bipednav_cli.runtime import CACHE_ENV, enable_float64

enable_float64()
# The commands the tests run keep their compiled executables in a folder of this session's,
# never in the user's cache.
if CACHE_ENV not in os.environ:
    os.environ[CACHE_ENV] = tempfile.mkdtemp(prefix="bipednav-jax-cache-")
    atexit.register(shutil.rmtree, os.environ[CACHE_ENV], ignore_errors=True)
