"""bipednav: terrain-mapping Gaussian processes and locomotion-aware planners for bipedal navigation."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("bipednav")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"
