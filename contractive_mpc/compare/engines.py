"""Where the cases of a comparison run: this process, joblib worker processes, or a Dask cluster.

:class:`_Engine` runs ``(index, case)`` items and reports each finished one in this process;
:func:`run_cases` is the public form (rows only). A Dask scheduler is probed before a client
connects to it (:data:`SCHEDULER_TIMEOUT`), and each Dask case has :data:`DASK_RETRIES` retries.
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Callable, Sequence

from ..errors import InvalidInputError, SchedulerUnreachableError
from ..validation import flag, integer, positive_float
from .cases import Case
from .controllers import _is_controller
from .run import _indexed

__all__ = ["DASK_RETRIES", "SCHEDULER_TIMEOUT", "run_cases"]

#: Retries of a Dask case whose execution raised (a worker that dies has its cases rescheduled anyway).
DASK_RETRIES = 3
#: Seconds to wait for a Dask scheduler to answer before refusing it.
SCHEDULER_TIMEOUT = 10.0


def _progress(total: int, enabled: bool, desc: str, initial: int = 0):
    from tqdm.auto import tqdm

    # disable=None: a bar on a terminal, none in a log file or CI
    return tqdm(total=total, initial=initial, desc=desc, unit="run", file=sys.stderr,
                disable=None if enabled else True)


def _check_n_jobs(n_jobs) -> int:
    expected = "-1 (one process per core) or an integer >= 1"
    value = integer("n_jobs", n_jobs, minimum=-1, expected=expected)
    if value == 0:
        raise InvalidInputError(f"n_jobs: expected {expected}, got 0")
    return value


def _connect(scheduler, timeout: float):
    """``(client, own)`` for a scheduler address or client; refuse one that does not answer in ``timeout`` s."""
    try:
        from dask.distributed import Client
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise InvalidInputError("scheduler: running on a Dask cluster needs dask.distributed "
                                "(pip install 'dask[distributed]')") from exc
    if isinstance(scheduler, Client):
        if scheduler.status not in ("running", "connecting"):
            raise SchedulerUnreachableError(f"scheduler: the client is {scheduler.status}, expected a running client")
        return scheduler, False
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise InvalidInputError(f"scheduler: expected an address such as 'tcp://host:8786' or a distributed.Client, "
                                f"got {scheduler!r}")
    try:
        _probe(scheduler, timeout)
        return Client(scheduler, timeout=f"{timeout}s", set_as_default=False), True
    except (OSError, TimeoutError) as exc:
        raise SchedulerUnreachableError(f"scheduler: no Dask scheduler answered at {scheduler} within {timeout:g} s "
                                        f"({type(exc).__name__}: {exc}); start one (dask scheduler) or check the "
                                        "address") from exc
    except ValueError as exc:  # a malformed address
        raise InvalidInputError(f"scheduler: {scheduler!r} is not a scheduler address ({exc})") from exc


def _probe(address: str, timeout: float) -> None:
    """Ask ``address`` who it is, over Dask's protocol, without a Client; raise unless a scheduler answers.

    A ``Client`` that fails to connect is left to the garbage collector, which prints a traceback
    when it cannot close it; and a service that is not a scheduler can make the client allocate
    whatever its first bytes say. So the address is checked first: its scheme, then an
    ``identity`` request answered within ``timeout`` seconds by a scheduler.

    Raises
    ------
    ValueError
        A malformed address or an unknown scheme.
    OSError
        Nobody answers, or what answers is not a Dask scheduler.
    """
    import asyncio
    from concurrent.futures import ThreadPoolExecutor

    from distributed.comm import connect
    from distributed.comm.addressing import parse_address, parse_host_port
    from distributed.comm.registry import backends

    scheme, location = parse_address(address)
    if scheme not in backends:
        raise ValueError(f"unknown address scheme {scheme!r} (known: {', '.join(sorted(backends))})")
    if scheme in ("tcp", "tls"):
        parse_host_port(location)  # ValueError for a port that is not a number

    async def identity():
        comm = await connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await asyncio.wait_for(comm.read(), timeout)
        finally:
            comm.abort()

    # In a thread: the caller may already run an event loop (a notebook).
    with ThreadPoolExecutor(1) as pool:
        try:
            answer = pool.submit(asyncio.run, identity()).result()
        except (OSError, TimeoutError):
            raise
        except Exception as exc:  # garbage from a service that is not Dask (MemoryError, decoding errors)
            raise OSError(f"what answers is not a Dask scheduler ({type(exc).__name__})") from exc
    if not isinstance(answer, dict) or answer.get("type") != "Scheduler":
        raise OSError(f"what answers is not a Dask scheduler (identity {str(answer)[:80]!r})")


class _Engine:
    """Where the cases run: this process, joblib workers, or a Dask cluster."""

    def __init__(self, n_jobs, scheduler, scheduler_timeout):
        self.n_jobs = _check_n_jobs(n_jobs)
        self.timeout = positive_float("scheduler_timeout", scheduler_timeout)
        self.client, self._own = (None, False) if scheduler is None else _connect(scheduler, self.timeout)

    @property
    def in_process(self) -> bool:
        return self.client is None and self.n_jobs == 1

    def close(self) -> None:
        if self._own and self.client is not None:
            self.client.close()
        self.client = None

    def run(self, items: list[tuple[int, Case]], done: Callable, *, with_run: bool, bar) -> None:
        """Run ``items`` and call ``done(i, row, run)`` in this process as each finishes."""
        if not items:
            return
        if self.client is not None:
            self._run_dask(items, done, with_run, bar)
        elif self.n_jobs == 1 or len(items) == 1:
            for i, case in items:
                _, row, run = _indexed(i, case, with_run)
                done(i, row, run)
                bar.update()
        else:
            from joblib import Parallel, delayed

            parallel = Parallel(n_jobs=self.n_jobs, return_as="generator_unordered")
            results = parallel(delayed(_indexed)(i, c, with_run) for i, c in items)
            try:
                for i, row, run in results:
                    done(i, row, run)
                    bar.update()
            finally:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", UserWarning)  # "N tasks ... have been cancelled": intended
                    results.close()  # on Ctrl-C (or an error in done): abort the cases still queued or running

    def _run_dask(self, items, done, with_run, bar) -> None:
        from dask.distributed import as_completed

        client = self.client
        futures = {client.submit(_indexed, i, case, with_run, pure=False, retries=DASK_RETRIES): i
                   for i, case in items}
        try:
            for future in as_completed(futures, loop=client.loop):
                _, row, run = future.result()
                done(futures[future], row, run)
                bar.update()
        finally:
            pending = [f for f in futures if not f.done()]
            if pending:
                client.cancel(pending)


def run_cases(cases: Sequence[Case], *, n_jobs: int = 1, scheduler=None, progress: bool = True,
              desc: str = "compare") -> list[dict]:
    """Run cases, in parallel, and return their rows in the order of ``cases``.

    Parameters
    ----------
    cases : sequence of Case
        What to run.
    n_jobs : int, optional
        Worker processes for joblib (``-1``: one per core; ``1``: in this process, the
        setting for timing). Ignored with ``scheduler``.
    scheduler : str or distributed.Client, optional
        Address of a running Dask scheduler (``"tcp://host:8786"``) or a client connected to
        one; the cases are then submitted to that cluster with ``dask.distributed``.
    progress : bool, optional
        Show a progress bar (on a terminal).
    desc : str, optional
        Label of the progress bar.

    Returns
    -------
    list of dict
        One row per case (see :func:`run_case`).

    Raises
    ------
    InvalidInputError
        For cases that are not :class:`Case` objects, a bad ``n_jobs``, or controller
        instances with parallel workers.
    SchedulerUnreachableError
        When ``scheduler`` does not answer within :data:`SCHEDULER_TIMEOUT` seconds.
    """
    cases = list(cases)
    bad = [c for c in cases if not isinstance(c, Case)]
    if bad:
        raise InvalidInputError(f"cases: expected Case objects (make_cases builds them), got {type(bad[0]).__name__}")
    progress = flag("progress", progress)
    engine = _Engine(n_jobs, scheduler, SCHEDULER_TIMEOUT)
    try:
        _refuse_instances_in_workers(cases, engine)
        rows: list[dict | None] = [None] * len(cases)

        def done(i, row, run):
            rows[i] = row

        bar = _progress(len(cases), progress, desc)
        try:
            engine.run(list(enumerate(cases)), done, with_run=False, bar=bar)
        finally:
            bar.close()
    finally:
        engine.close()
    return rows  # type: ignore[return-value]


def _refuse_instances_in_workers(cases, engine) -> None:
    if engine.in_process:
        return
    inst = sorted({c.algorithm for c in cases if c.controller is not None and _is_controller(c.controller)})
    if inst:
        raise InvalidInputError(f"algorithms: {inst} are controller instances, which run in this process only; "
                                "with n_jobs != 1 or a scheduler pass a factory(model, scenario, horizon) instead "
                                "(module docstring of contractive_mpc.compare)")
