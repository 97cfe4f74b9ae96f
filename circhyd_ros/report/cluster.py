"""The executor a campaign runs on: the local process pool, or a Dask distributed cluster.

``--scheduler tcp://HOST:PORT`` (compare, robustness, tune) connects a ``distributed.Client`` and
submits through its ``get_executor()``: a :class:`concurrent.futures.Executor` whose futures are
real ``concurrent.futures.Future`` objects, which :func:`~circhyd_ros.report.executor.run_all`
needs for ``as_completed`` (a bare Dask future is not one).  Workers must import circhyd_ros
(the same installed version).  Start a cluster on this machine, loopback only:
``dask scheduler --host 127.0.0.1 --port 8786`` and ``dask worker tcp://127.0.0.1:8786``.
"""
from __future__ import annotations

import argparse
import contextlib
import re
from concurrent.futures import Executor
from typing import Iterator

#: Seconds to wait for the scheduler before giving up.
CONNECT_TIMEOUT_S = 10.0
_ADDRESS = re.compile(r"tcp://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):([0-9]{1,5})")


def scheduler_address(text: str) -> str:
    """``tcp://HOST:PORT`` checked (argparse ``type``); ArgumentTypeError with the form otherwise."""
    match = _ADDRESS.fullmatch(text.strip())
    if match is None or not 0 < int(match.group(2)) < 65536:
        raise argparse.ArgumentTypeError(f"expected tcp://HOST:PORT (e.g. tcp://127.0.0.1:8786), got {text!r}")
    return text.strip()


def add_scheduler_argument(parser: argparse.ArgumentParser) -> None:
    """The ``--scheduler`` option, one wording for every campaign tool."""
    parser.add_argument("--scheduler", type=scheduler_address, default=None, metavar="tcp://HOST:PORT",
                        help="run on this Dask distributed scheduler instead of a local process pool "
                             "(--jobs is then ignored)")


class SchedulerError(RuntimeError):
    """The Dask scheduler cannot be reached (the message names the address)."""


@contextlib.contextmanager
def dask_executor(address: str, timeout: float = CONNECT_TIMEOUT_S) -> Iterator[Executor]:
    """A ``concurrent.futures`` executor on the Dask scheduler at ``address``; closed on exit."""
    from distributed import Client

    try:
        client = Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise SchedulerError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
    try:
        yield client.get_executor()
    finally:
        client.close()


@contextlib.contextmanager
def campaign_executor(scheduler: str | None) -> Iterator[Executor | None]:
    """The Dask executor of ``scheduler``, or None: :func:`run_all`'s own local pool (all cores)."""
    if scheduler is None:
        yield None
    else:
        with dask_executor(scheduler) as executor:
            yield executor
