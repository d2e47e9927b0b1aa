"""Where pogo's own files live: found relative to the package, never the current directory.

In a wheel, ``conf/`` and ``migrations/`` are installed inside the package;
in a source checkout (editable install) they sit beside it.
"""

from __future__ import annotations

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
