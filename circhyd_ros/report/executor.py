"""Campaign runs on one concurrent.futures-style executor (the one home of the process pool).

:func:`local_executor` is a spawn-context :class:`~concurrent.futures.ProcessPoolExecutor` over
all cores; anything with ``submit(fn, *args) -> Future`` whose futures
:func:`concurrent.futures.as_completed` accepts (a Dask ``distributed.Client`` among them) can be
passed instead.  ``fn`` and its arguments must be picklable (module-level functions, dataclasses).
"""
from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from typing import Any, Callable, Sequence


def local_executor(jobs: int | None = None) -> ProcessPoolExecutor:
    """A process pool of ``jobs`` workers (default os.cpu_count()); spawn: never fork rclpy/DDS threads."""
    return ProcessPoolExecutor(max_workers=max(1, int(jobs or os.cpu_count() or 1)),
                               mp_context=multiprocessing.get_context("spawn"))


def run_all(fn: Callable[[Any], Any], items: Sequence[Any], *, executor: Executor | None = None,
            jobs: int | None = None, on_done: Callable[[int, Any], None] | None = None,
            on_error: Callable[[int, BaseException], Any] | None = None) -> list[Any]:
    """``[fn(item) for item in items]``, in parallel; results in the order of ``items``.

    ``on_done(index, result)`` is called in this process as each run finishes (in completion
    order).  A run whose worker raised or died gets ``on_error(index, exc)`` as its result (the
    exception is re-raised without ``on_error``).  ``jobs == 1`` and no executor: in this process.
    """
    results: list[Any] = [None] * len(items)

    def finish(i: int, result: Any) -> None:
        results[i] = result
        if on_done is not None:
            on_done(i, result)

    if executor is None and (jobs == 1 or len(items) <= 1):
        for i, item in enumerate(items):
            try:
                result = fn(item)
            except Exception as exc:  # noqa: BLE001 - reported through on_error like a worker's
                if on_error is None:
                    raise
                result = on_error(i, exc)
            finish(i, result)
        return results
    own = executor is None
    pool = local_executor(min(int(jobs or os.cpu_count() or 1), len(items))) if own else executor
    try:
        futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
        try:
            for future in as_completed(futures):
                i = futures[future]
                try:
                    result = future.result()
                except Exception as exc:  # noqa: BLE001 - e.g. BrokenProcessPool: a worker died
                    if on_error is None:
                        raise
                    result = on_error(i, exc)
                finish(i, result)
        except BaseException:
            for future in futures:
                future.cancel()
            raise
    finally:
        if own:
            pool.shutdown(cancel_futures=True)
    return results
