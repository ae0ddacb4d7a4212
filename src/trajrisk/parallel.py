"""Where the work units of a batch run: here, one after another, or on Dask.

A batch (scenario files, the environments of an experiment) is a list of
independent work units, each a picklable function of one item. An executor
maps the function over the items and yields ``(position, result)`` pairs
as the units finish:

* :class:`SerialExecutor` (``jobs=1``, the default) runs them in this
  process, in order, and imports nothing beyond the standard library;
* :class:`DaskExecutor` hands them to ``dask.distributed`` workers: a
  ``LocalCluster`` of ``jobs`` single-threaded worker processes on this
  machine, or the workers of a running scheduler (``scheduler="tcp://HOST:PORT"``,
  started with ``dask scheduler`` and ``dask worker ADDRESS``).

Results never depend on the executor: every unit derives its random numbers
from its own item (an index and the command-line seed), never from the
order it runs in, so a parallel run gives the serial run's numbers. Whatever
consumes the results (checkpoints, output files) runs in the calling process,
once per unit, as each finishes.

Dask is an optional dependency (``pip install 'trajrisk[dask]'``); it is
imported only when a Dask executor is asked for.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Iterator, Sequence

__all__ = ["SerialExecutor", "DaskExecutor", "TaskFailed", "DaskUnavailable", "executor", "CONNECT_TIMEOUT"]

#: Seconds to wait for a scheduler to answer, and then for its first worker.
CONNECT_TIMEOUT = 20.0


class DaskUnavailable(ValueError):
    """Dask is not installed, or its scheduler cannot be reached (one line)."""


@dataclass(frozen=True)
class TaskFailed:
    """A unit whose execution failed outside its own code (a worker died, its
    result could not be transferred): what ``failures="return"`` yields in
    place of a result. ``message`` is one line."""

    message: str


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{exc.__class__.__name__}: {text[0]}" if text else exc.__class__.__name__


def _in_order(pairs: Iterable[tuple[int, Any]]) -> Iterator[tuple[int, Any]]:
    """Re-yield ``(position, result)`` pairs arriving in any order by position,
    each as soon as every earlier position has been yielded."""
    waiting: dict[int, Any] = {}
    nxt = 0
    for k, value in pairs:
        waiting[k] = value
        while nxt in waiting:
            yield nxt, waiting.pop(nxt)
            nxt += 1


@dataclass(frozen=True)
class SerialExecutor:
    """Every unit in this process, one after another, in order."""

    workers: int = 1

    def imap(self, fn: Callable[[Any], Any], items: Sequence, ordered: bool = False,
             failures: str = "raise") -> Iterator[tuple[int, Any]]:
        """``(position, fn(items[position]))`` for each item, in order.

        Parameters
        ----------
        fn : callable
            The work unit; a module-level function (or a ``functools.partial``
            of one) so that the Dask executor can ship it.
        items : sequence
        ordered : bool
            Yield in the items' order (the serial order anyway).
        failures : {"raise", "return"}
            What an exception of a unit does: propagate, or be yielded as a
            :class:`TaskFailed` in place of the result.
        """
        _check_failures(failures)
        for k, item in enumerate(items):
            if failures == "raise":
                yield k, fn(item)
                continue
            try:
                value = fn(item)
            except Exception as e:  # noqa: BLE001 - reported as that unit's failure
                value = TaskFailed(_one_line(e))
            yield k, value


def _check_failures(failures: str) -> None:
    if failures not in ("raise", "return"):
        raise ValueError(f"failures: expected 'raise' or 'return', got {failures!r}")


class DaskExecutor:
    """The units on the workers of a ``dask.distributed`` client.

    Parameters
    ----------
    client : distributed.Client
        Connected to a scheduler with workers (see :func:`executor`).
    """

    def __init__(self, client):
        self.client = client

    @property
    def workers(self) -> int:
        """Worker threads currently available (for information)."""
        return sum(self.client.nthreads().values())

    def imap(self, fn: Callable[[Any], Any], items: Sequence, ordered: bool = False,
             failures: str = "raise") -> Iterator[tuple[int, Any]]:
        """``(position, fn(items[position]))`` as the units finish on the
        workers (with ``ordered``, in the items' order, each as soon as the
        ones before it are done). See :meth:`SerialExecutor.imap`.

        Leaving the loop early (an exception, an interrupt) cancels the units
        not yet finished.
        """
        _check_failures(failures)
        pairs = self._as_completed(fn, list(items), failures)
        return _in_order(pairs) if ordered else pairs

    def _as_completed(self, fn, items: list, failures: str) -> Iterator[tuple[int, Any]]:
        from distributed import as_completed

        if not items:
            return
        # pure=False: the same item submitted twice (two runs on one
        # scheduler) is computed twice, never shared by key
        futures = self.client.map(fn, items, pure=False)
        position = {f.key: k for k, f in enumerate(futures)}
        pending = set(position)
        try:
            for future in as_completed(futures):
                k = position[future.key]
                try:
                    value = future.result()
                except Exception as e:  # noqa: BLE001 - the unit's own exception, re-raised or reported
                    if failures == "raise":
                        raise
                    value = TaskFailed(_one_line(e))
                finally:
                    pending.discard(future.key)
                    future.release()
                yield k, value
        finally:
            left = [f for f in futures if f.key in pending]
            if left:
                self.client.cancel(left)


def _distributed():
    try:
        import distributed
    except ImportError:
        raise DaskUnavailable("needs Dask, which is not installed (pip install 'trajrisk[dask]')") from None
    return distributed


@contextmanager
def executor(jobs: int = 1, scheduler: str | None = None):
    """The executor of a run, as a context manager that shuts it down.

    Parameters
    ----------
    jobs : int
        Worker processes on this machine; 1 (the default) runs everything in
        this process without importing Dask.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://HOST:PORT``); its workers
        run the units and ``jobs`` is ignored.

    Yields
    ------
    SerialExecutor or DaskExecutor

    Raises
    ------
    DaskUnavailable
        Dask is needed and not installed, or the scheduler does not answer
        or has no worker within :data:`CONNECT_TIMEOUT` seconds.
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs: expected a positive integer, got {jobs!r}")
    if scheduler is None and jobs == 1:
        yield SerialExecutor()
        return
    if scheduler is not None:
        distributed = _distributed()
        with _connect(distributed, scheduler) as client:
            yield DaskExecutor(client)
        return
    distributed = _distributed()
    import logging

    # single-threaded worker processes: most of the work (the interpreter, small
    # numpy calls) holds the GIL, and Dask's nanny pins each worker's BLAS to
    # one thread (no oversubscription); on
    # the loopback address only, no dashboard, its HTTP server on a free port
    with _sigint_ignored():
        cluster = distributed.LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True, host="127.0.0.1",
                                           dashboard_address=None, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                                           silence_logs=logging.ERROR)
    with cluster, distributed.Client(cluster) as client:
        yield DaskExecutor(client)


@contextmanager
def _sigint_ignored():
    """SIGINT ignored while the worker processes start: they inherit the
    disposition, so a Ctrl-C at the terminal (sent to the whole process
    group) interrupts this process alone, which then shuts the workers down,
    instead of killing each worker mid-task with its own traceback. The
    price: a Ctrl-C during the start-up itself (a second or two) is lost.
    (Outside the main thread signals cannot be changed, and nothing is.)"""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextmanager
def _connect(distributed, address: str):
    try:
        client = distributed.Client(address, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError, ValueError) as e:
        detail = (str(e).strip().splitlines() or [e.__class__.__name__])[0]
        raise DaskUnavailable(f"cannot connect to the scheduler ({detail})") from None
    try:
        try:
            client.wait_for_workers(1, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError):
            raise DaskUnavailable(f"the scheduler has no worker after {CONNECT_TIMEOUT:g} s "
                                  f"(start some with: dask worker {address})") from None
        yield client
    finally:
        client.close()
