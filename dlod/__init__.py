"""dlod: robot manipulation of deformable linear objects by detecting contact state transitions."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("dlod")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0+unknown"
