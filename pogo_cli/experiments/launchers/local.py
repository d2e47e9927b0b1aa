"""Seeds on ``spec.n_jobs`` loky worker processes (joblib) of this machine."""

from __future__ import annotations

import os
import signal
import sys
import warnings
from typing import Iterable, Iterator

from pogo_cli.experiments.launchers import seed_batches, train_batch


def train_in_worker(spec, seeds, parent_pid):
    if os.getpid() != parent_pid:
        # Ctrl-C reaches the whole process group; only the parent acts on it
        # (it reports what is stored and joblib then stops the workers).
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    # The trainer (torch, or JAX) is imported here, in the worker: the parent never loads it.
    return train_batch(spec, seeds)


def _spawn_workers_deaf_to_sigint() -> None:
    """Start every loky worker with SIGINT blocked, from its first instruction on.

    A terminal's Ctrl-C goes to the whole process group. The parent alone acts
    on it (it says what is stored and stops the workers); a worker that got
    it while starting up, before any pogo code ran in it, printed a
    KeyboardInterrupt traceback. A blocked signal mask survives fork and
    exec, and Python does not unblock it, so each worker is spawned with
    SIGINT blocked in the spawning thread, for the microseconds of the fork
    only: a Ctrl-C to the parent in that moment stays pending and is
    delivered right after, never lost. SIGTERM and SIGKILL still end workers.
    """
    # joblib (and loky) only once seeds run: shutdown_workers, called after a Ctrl-C, must find
    # loky unimported unless it started workers (tests/test_signals.py).
    from joblib.externals.loky.backend import fork_exec as module

    if getattr(module.fork_exec, "_pogo_sigint_blocked", False):
        return
    spawn = module.fork_exec

    def fork_exec(*args, **kwargs):
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            return spawn(*args, **kwargs)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)

    fork_exec._pogo_sigint_blocked = True
    module.fork_exec = fork_exec


def run_seeds(spec, seeds: Iterable[int]) -> Iterator:
    """Train ``seeds`` on ``spec.n_jobs`` loky workers; yields SeedResults as they finish."""
    # joblib (and loky) only once seeds run, as in _spawn_workers_deaf_to_sigint.
    from joblib import Parallel, delayed

    seeds = list(seeds)
    if not seeds:
        return iter(())
    _spawn_workers_deaf_to_sigint()
    # loky's resource tracker (a child process sharing our stderr) frees the
    # semaphores of workers stopped by Ctrl-C, and warns that it did. That
    # clean-up is the expected path after an interrupt, and pogo has already
    # said what is stored in one line; the tracker inherits this filter.
    quiet = "ignore:resource_tracker:UserWarning"
    existing = os.environ.get("PYTHONWARNINGS", "")
    if quiet not in existing:
        os.environ["PYTHONWARNINGS"] = f"{existing},{quiet}" if existing else quiet
    # When a Ctrl-C closes the result generator, joblib warns in this process that it cancelled
    # the seeds still running; pogo's one line already says what is stored and how to resume.
    warnings.filterwarnings("ignore", message=r"\d+ tasks which were still being processed by the workers "
                            r"have been cancelled", category=UserWarning)
    batches = seed_batches(spec, seeds)
    n_jobs = min(spec.n_jobs, len(batches))
    parallel = Parallel(n_jobs=n_jobs, backend="loky", return_as="generator_unordered")
    jobs = parallel(delayed(train_in_worker)(spec, batch, os.getpid()) for batch in batches)
    return _each_seed(jobs)


def _each_seed(jobs) -> Iterator:
    """The SeedResults of each job as it finishes, one by one (the parent stores each on its own);
    closing this closes joblib's generator at once, which cancels the jobs still running."""
    try:
        for results in jobs:
            yield from results
    finally:
        jobs.close()


def shutdown_workers() -> None:
    """Stop loky's idle worker pool now, so no executor thread is left for interpreter exit.

    Left running, its management thread is joined at exit, where a Ctrl-C
    surfaces as "Exception ignored in threading" instead of pogo's message.
    """
    # Looked up, never imported: a Ctrl-C may have cut loky's import short, and
    # importing it again here would fail on the partly initialised module. If
    # it was never imported, no worker was started.
    module = sys.modules.get("joblib.externals.loky.reusable_executor")
    executor = getattr(module, "_executor", None)
    if executor is not None:
        executor.shutdown(wait=True, kill_workers=True)
