"""Tiered kernels: the simulator's kernels run as plain Python until a process needs numba's.

numba costs a process about 0.9 s before its first compiled call, even with
every kernel in its on-disk cache: 0.4 s to import, 0.5 s to set up its
typing and target registries when the first cached kernel is loaded. One
design simulated by the same code as plain Python takes about 12 ms. So a
process that simulates only a few designs (``pogo simulate`` of one design,
a test, a report's figure) never loads numba, and numba is loaded, and the
kernels compiled or taken from its cache, once a process has simulated more
than :data:`INTERPRETED_DESIGNS` designs, or asks for a batch that would take
it past that (a JIT's interpreter tier, in effect).

The kernels are written once, as numba nopython code that is also valid
Python: :func:`kernel` registers a function and returns it unchanged, and
:func:`compile_kernels` rebinds every registered name in its module to a
numba dispatcher (``numba.njit`` with the options given here). Both tiers
give the same bits (tests/test_tiered_kernels.py); only the time differs.

Code outside the kernel's module must reach kernels as module attributes
(``simulator.simulate_design``), never as names imported before the switch.

This module imports nothing heavy; numba is imported by
:func:`compile_kernels` only.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

#: Designs a process simulates as plain Python before it loads numba: numba's
#: start costs about as much as 70 designs in Python, and a batch of many
#: designs would cost far more than it.
INTERPRETED_DESIGNS = 16
#: RK4 contact steps a process integrates as plain Python at most (about 0.3 s of it): one
#: stiff design, or a long controlled episode, is worth numba's start on its own.
INTERPRETED_STEPS = 300_000

#: (module globals, name, function, numba.njit options) of every registered
#: kernel, in registration order.
_KERNELS: list[tuple[dict[str, Any], str, Callable, dict[str, Any]]] = []
#: Extra rebinding done at the switch: (module globals, name, factory of the
#: compiled object), e.g. prange and intrinsics.
_COMPILED_NAMES: list[tuple[dict[str, Any], str, Callable[[], Any]]] = []

#: Functions run at the switch, before numba is imported.
_BEFORE_COMPILE: list[Callable[[], None]] = []

_lock = threading.Lock()
_compiled = False
_designs_interpreted = 0
_steps_interpreted = 0


def kernel(**options: Any) -> Callable[[Callable], Callable]:
    """Decorator: register a function as a kernel compiled with ``numba.njit(**options)``.

    Returns the function itself, so until :func:`compile_kernels` it runs as
    plain Python.
    """
    def register(function: Callable) -> Callable:
        _KERNELS.append((function.__globals__, function.__name__, function, dict(options)))
        if _compiled:  # a module imported after the switch: its kernels are numba's at once
            # numba only after the switch: the Python tier never imports it (this module's point).
            import numba

            return numba.njit(**options)(function)
        return function
    return register


def compiled_name(namespace: dict[str, Any], name: str, factory: Callable[[], Any]) -> None:
    """At the switch, bind ``namespace[name]`` to ``factory()`` (imports numba's objects lazily);
    after it, at once."""
    _COMPILED_NAMES.append((namespace, name, factory))
    if _compiled:
        namespace[name] = factory()


def before_compile(hook: Callable[[], None]) -> None:
    """Run ``hook()`` at the switch, before numba is imported (e.g. to steer numba's own imports);
    after the switch (a module imported later), at once: still before its kernels first load."""
    _BEFORE_COMPILE.append(hook)
    if _compiled:
        hook()


def is_compiled() -> bool:
    """True once the kernels are numba's."""
    return _compiled


def compile_kernels() -> None:
    """Load numba and rebind every registered kernel to its dispatcher (idempotent, thread-safe).

    The dispatchers compile, or load from numba's cache, on their first call.
    """
    global _compiled
    if _compiled:
        return
    with _lock:
        if _compiled:
            return
        for hook in _BEFORE_COMPILE:
            hook()
        # numba only at the switch, after the hooks: the Python tier never imports it.
        import numba

        # A name that no longer holds what was registered (a benchmark's stand-in) is left alone.
        for namespace, name, factory in _COMPILED_NAMES:
            namespace[name] = factory()
        for namespace, name, function, options in _KERNELS:
            if namespace.get(name) is function:
                namespace[name] = numba.njit(**options)(function)
        _compiled = True


def use_for(n_designs: int, steps: int = 0) -> bool:
    """Decide the tier for a call that simulates ``n_designs`` with about ``steps`` RK4 contact
    steps in all (physics.stepping's bound; 0 if unknown); True when it runs compiled.

    Counts what ran as Python; switches to numba once the process's designs would pass
    :data:`INTERPRETED_DESIGNS` or its steps :data:`INTERPRETED_STEPS`.
    """
    global _designs_interpreted, _steps_interpreted
    if _compiled:
        return True
    with _lock:
        if (_designs_interpreted + n_designs <= INTERPRETED_DESIGNS
                and _steps_interpreted + steps <= INTERPRETED_STEPS):
            _designs_interpreted += n_designs
            _steps_interpreted += steps
            return False
    compile_kernels()
    return True
