"""Suite-wide setup: JAX in float64, as the `bipednav` entry point runs it.

Called when pytest imports this file, before it imports any test module: several test modules
build JAX arrays at import (and jit compiles keyed on the dtype), so a session fixture would be
too late for them.
"""

from bipednav_cli.runtime import enable_float64

enable_float64()
