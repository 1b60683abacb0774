"""The toolkit's version, as installed (``hfo --version``, the report's header)."""

from __future__ import annotations

from importlib import metadata

__all__ = ["toolkit_version"]


def toolkit_version() -> str:
    """The installed version of ``hfo_analysis`` (``"unknown"`` when it runs from a source tree not installed)."""
    try:
        return metadata.version("hfo_analysis")
    except metadata.PackageNotFoundError:
        return "unknown"
