"""The Rerun SDK, an optional extra: imported here only, with one line on how to install it."""

from __future__ import annotations

from types import ModuleType

# The version the viewer is written and tested against (pyproject.toml's `viz` extra).
RERUN_VERSION = "0.46.1"
INSTALL_HINT = (
    f"hmpo view needs the Rerun SDK: pip install 'hmpo[viz]' (rerun-sdk=={RERUN_VERSION})"
)


class RerunMissing(RuntimeError):
    """The Rerun SDK is not installed; the message says how to install it."""


def import_rerun() -> ModuleType:
    """The ``rerun`` module, or :class:`RerunMissing` with :data:`INSTALL_HINT`."""
    try:
        import rerun
    except ImportError:
        raise RerunMissing(INSTALL_HINT) from None
    return rerun
