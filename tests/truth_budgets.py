"""Small search budgets for tests that need a ground truth but not a converged one."""

from contextlib import contextmanager

from pogo_cli.tasks.control import truth

#: find_trajectory_optimum's keywords: two quick restarts of every stage.
TRAJECTORY = dict(restarts=2, max_restarts=2, de_evaluations=600, switch_evaluations=100,
                  period_evaluations=800, cma_evaluations=0)
_MODULE = dict(RESTARTS=2, MAX_RESTARTS=2, DE_EVALUATIONS=600, SWITCH_EVALUATIONS=100,
               PERIOD_EVALUATIONS=800, CMA_EVALUATIONS=0)


def small(monkeypatch) -> None:
    """Make `pogo optimum task=control`'s default search small for this test."""
    for name, value in _MODULE.items():
        monkeypatch.setattr(truth, name, value)


@contextmanager
def small_budgets():
    """:func:`small` for a block (module-scoped fixtures, which have no monkeypatch)."""
    old = {name: getattr(truth, name) for name in _MODULE}
    try:
        for name, value in _MODULE.items():
            setattr(truth, name, value)
        yield
    finally:
        for name, value in old.items():
            setattr(truth, name, value)
