"""Seeds as futures on an existing Dask distributed cluster.

Dask's own futures and ``as_completed``, not joblib's dask backend: joblib
1.6 waits forever when a task ends in ``KilledWorker`` (a task whose workers
keep dying). Here such a seed is yielded as a :class:`SeedFailure` and the
other seeds still land. Each seed is one task with a key derived from the
experiment and the seed, so a task Dask recomputes after a worker loss is
still one result; the store's ON CONFLICT DO NOTHING keeps a seed that
arrives twice (from two pogo processes) stored once.
"""

from __future__ import annotations

import logging
from typing import Callable, Iterable, Iterator

from distributed import Client, as_completed
from distributed.scheduler import KilledWorker

from pogo_cli.core.results import SeedFailure
from pogo_cli.errors import RuntimeFault
from pogo_cli.experiments.launchers import seed_batches, train_batch, train_seed


def train_on_worker(spec, seed: int):
    """The task: one seed, trained on a Dask worker (torch with one thread, like a loky worker)."""
    return train_seed(spec, seed)


def train_batch_on_worker(spec, seeds: tuple[int, ...]):
    """The task of a batch of seeds that train together in one process (PPO on JAX): their
    SeedResults, in order."""
    return train_batch(spec, seeds)


def connect(address: str, timeout_s: float):
    """A Client of the scheduler at ``address``, or a one-line RuntimeFault.

    A Client whose constructor fails is closed here: left to ``Client.__del__``,
    its close times out at interpreter exit and prints a traceback.
    """
    # The client side of distributed logs retries and closes on stderr; pogo
    # reports a failure itself, in one line. (distributed's config gives some of
    # its loggers, e.g. distributed.client, their own level.)
    for name in ["distributed", *logging.root.manager.loggerDict]:
        if name == "distributed" or name.startswith("distributed."):
            logging.getLogger(name).setLevel(logging.CRITICAL)
    client = Client.__new__(Client)
    try:
        client.__init__(address, timeout=timeout_s, set_as_default=False)
    except BaseException as exc:
        _discard(client)
        if isinstance(exc, (OSError, TimeoutError)):
            raise RuntimeFault(f"launcher.address {address}: no Dask scheduler answered within "
                               f"{timeout_s:g} s ({type(exc).__name__}: "
                               f"{' '.join(str(exc).split())[:200]})") from None
        if isinstance(exc, Exception):
            raise RuntimeFault(f"launcher.address {address}: cannot connect to the Dask scheduler "
                               f"({type(exc).__name__}: {' '.join(str(exc).split())[:200]})") from None
        raise
    return client


def _discard(client) -> None:
    """Close a Client that failed to start, quietly and at once (best effort)."""
    try:
        client.close(timeout=2)
    except Exception:
        pass
    if getattr(client, "status", "closed") != "closed":
        client.status = "closed"  # so that Client.__del__ does not try again


def preflight(specs) -> None:
    """Connect to each distinct scheduler of ``specs`` once and close: RuntimeFault if one does not answer."""
    seen = set()
    for spec in specs:
        key = (spec.launcher.address, spec.launcher.connect_timeout_s)
        if key not in seen:
            seen.add(key)
            connect(*key).close()


def run_seeds(spec, seeds: Iterable[int], task: Callable = train_on_worker) -> Iterator:
    """Submit one task per seed and yield SeedResults (or SeedFailures) in completion order."""
    seeds = list(seeds)
    if not seeds:
        return
    client = connect(spec.launcher.address, spec.launcher.connect_timeout_s)
    futures = {}
    try:
        for batch in seed_batches(spec, seeds):
            if len(batch) == 1:
                key = f"pogo-{spec.config_hash[:16]}-seed-{batch[0]}"
                futures[client.submit(task, spec, batch[0], key=key, pure=False)] = batch
            else:
                key = f"pogo-{spec.config_hash[:16]}-seeds-{'-'.join(map(str, batch))}"
                futures[client.submit(train_batch_on_worker, spec, batch, key=key, pure=False)] = batch
        for future in as_completed(list(futures), loop=client.loop):
            batch = futures[future]
            try:
                result = future.result()
            except KilledWorker as exc:
                for seed in batch:
                    yield SeedFailure(seed, f"KilledWorker: its task killed the workers that ran it ({exc})")
                continue
            finally:
                future.release()
            yield from (result if len(batch) > 1 else [result])
    finally:
        # Interrupted or failed: nothing left running on the cluster for us.
        pending = [f for f in futures if not f.done()]
        if pending:
            client.cancel(pending)
        client.close()
