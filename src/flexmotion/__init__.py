"""flexmotion: minimum-time planning for flexible manipulators."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("flexmotion")
except PackageNotFoundError:  # imported from a source tree that was not installed
    __version__ = "unknown"

__all__ = ["__version__"]
