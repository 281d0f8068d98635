"""Domain errors. The CLI turns every `BipednavError` into one line on stderr and exit code 1."""


class BipednavError(Exception):
    """Base class of every error a user can cause with bad input."""


class ConfigError(BipednavError):
    """An unknown config key, a malformed value or a malformed YAML file."""


class TerrainError(BipednavError):
    """A terrain that cannot be found, read or interpreted."""


class RegistryError(BipednavError):
    """An unknown name asked of a registry (kernels, terrains, ...)."""


class OutputError(BipednavError):
    """An output location that cannot be written."""
