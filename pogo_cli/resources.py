"""Where pogo's own files live: found relative to the package, never the current directory.

In a wheel, ``conf/`` and ``migrations/`` are installed inside the package;
in a source checkout (editable install) they sit beside it.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

_PACKAGE_DIR = Path(__file__).resolve().parent


def _find(name: str) -> Path:
    for candidate in (_PACKAGE_DIR / name, _PACKAGE_DIR.parent / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"pogo installation is missing its {name}/ directory")


def config_dir() -> Path:
    """The Hydra config directory (``conf/``)."""
    return _find("conf")


def migrations_dir() -> Path:
    """The Alembic migrations directory (``migrations/``)."""
    return _find("migrations")


def cache_dir() -> Path | None:
    """pogo's cache folder (composed configs): ``$POGO_CACHE_DIR``, else the user's cache
    folder (``$XDG_CACHE_HOME/pogo``, ``~/.cache/pogo``; ``%LOCALAPPDATA%\\pogo\\cache`` on
    Windows). ``POGO_CACHE_DIR=`` (empty) turns caching off: None."""
    given = os.environ.get("POGO_CACHE_DIR")
    if given is not None:
        return Path(given) if given else None
    if sys.platform == "win32" and os.environ.get("LOCALAPPDATA"):
        return Path(os.environ["LOCALAPPDATA"]) / "pogo" / "cache"
    base = os.environ.get("XDG_CACHE_HOME")
    return (Path(base) if base and os.path.isabs(base) else Path.home() / ".cache") / "pogo"
