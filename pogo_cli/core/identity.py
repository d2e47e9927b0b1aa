"""The one identity hash: what an experiment, a sweep or a ground truth is stored under.

An identity is a JSON-able mapping of everything that changes a result (the normalised config
sections, without keys such as ``n_jobs`` that do not). Its hash is the sha256 of its canonical
JSON: keys sorted, at any depth.

Two spacings exist because two were stored: experiments have been hashed with compact
separators (``","`` and ``":"``) since 0.1.0, ground truths and sweeps with Python's default
ones (``", "`` and ``": "``). Re-hashing either would change every hash in every user's
database, so :func:`identity_hash` names the form instead (``EXPERIMENT`` or ``TRUTH``); the
committed release databases of ``tests/assets`` check both.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

#: JSON separators of an experiment's identity (compact).
EXPERIMENT = (",", ":")
#: JSON separators of a ground truth's or a sweep's identity (Python's defaults).
TRUTH = (", ", ": ")


def canonical_json(identity: Any, separators: tuple[str, str] = TRUTH) -> str:
    """``identity`` as canonical JSON: keys sorted at every depth, the given separators."""
    return json.dumps(identity, sort_keys=True, separators=separators)


def identity_hash(identity: Any, separators: tuple[str, str] = TRUTH) -> str:
    """sha256 (64 hex digits) of ``identity``'s canonical JSON."""
    return hashlib.sha256(canonical_json(identity, separators).encode()).hexdigest()
