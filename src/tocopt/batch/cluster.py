"""The Dask cluster of a batch: an embedded ``LocalCluster`` on loopback (its workers
ignore Ctrl-C and keep quiet about a heartbeat that meets the closing scheduler), or a
client of a scheduler given by address; and the checks made before either starts.

Only this package (and ``tocopt map``'s plot) imports Dask; the core does not.
"""

from __future__ import annotations

import contextlib
import logging
import os

from tocopt.errors import InputError
from tocopt.machine_memory import available_memory

__all__ = ["embedded_cluster", "EmbeddedWorker", "HeartbeatAtClose", "nworkers",
           "worker_cap", "check_workers", "check_scheduler", "WORKERS_PER_CORE",
           "WORKER_MEMORY"]

#: At most this many embedded worker processes per core: a solve keeps its core busy,
#: so more processes than cores only share them (a few more hide the start-up).
WORKERS_PER_CORE = 4

#: Memory set aside per embedded worker process [bytes]: a worker with tocopt,
#: Pinocchio and Dask imported holds about 200 MB; 256 MiB leaves room for a solve.
WORKER_MEMORY = 256 * 2**20


def worker_cap(cores: int, available: int | None) -> int:
    """The most embedded workers: ``WORKERS_PER_CORE`` per core, and no more than
    ``available`` bytes of memory hold at ``WORKER_MEMORY`` each (at least 1)."""
    cap = WORKERS_PER_CORE * max(1, cores)
    if available is not None:
        cap = min(cap, available // WORKER_MEMORY)
    return max(1, int(cap))


def check_workers(workers: int | None) -> None:
    """Refuse a worker count below 0 or above :func:`worker_cap` for this machine
    (:class:`tocopt.InputError`, before anything starts)."""
    if workers is None:
        return
    if isinstance(workers, bool) or int(workers) != workers or workers < 0:
        raise InputError(f"workers must be a whole number >= 0, got {workers!r}")
    cores = os.cpu_count() or 1
    available = available_memory()
    cap = worker_cap(cores, available)
    if workers > cap:
        memory = "" if available is None else f" and {available / 2**30:.1f} GiB available"
        raise InputError(
            f"{workers} workers is more than this machine runs well: at most {cap} "
            f"({WORKERS_PER_CORE} per core on {cores} cores{memory}, "
            f"{WORKER_MEMORY // 2**20} MiB per worker); for more, start a Dask cluster on "
            "several machines and give its --scheduler")


def check_scheduler(address: str) -> str:
    """A scheduler address as Dask reads it (``tcp://HOST:PORT``, ``HOST:PORT``, ...);
    :class:`tocopt.InputError` naming the expected form otherwise."""
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, location = parse_address(str(address), strict=False)
        if scheme in ("tcp", "tls", "ws", "wss"):
            parse_host_port(location)
    except (ValueError, TypeError) as exc:
        raise InputError(f"scheduler {address!r} is not a Dask scheduler address ({exc}); "
                         "give tcp://HOST:PORT, e.g. tcp://127.0.0.1:8786") from None
    return str(address)


@contextlib.contextmanager
def embedded_cluster(workers: int | None = None, *, scheduler: str | None = None,
                     client=None):
    """A ``distributed.Client``: the one given, one connected to ``scheduler``, or an
    embedded ``LocalCluster`` of ``workers`` single-threaded worker processes (default:
    one per core) listening on 127.0.0.1 only, dashboard off. What this opens, it closes.

    Raises
    ------
    InputError
        ``workers`` beyond :func:`worker_cap`, a ``scheduler`` that is not an address,
        or no scheduler answering at it within 20 s.
    """
    if client is not None:
        yield client
        return
    from distributed import Client, LocalCluster

    if scheduler is not None:
        check_scheduler(scheduler)
        try:
            c = Client(scheduler, timeout="20s")
        except OSError as exc:  # includes the TimeoutError of no scheduler there
            raise InputError(f"no Dask scheduler answered at {scheduler!r} within 20 s ({exc})") from None
        with c:
            yield c
        return
    check_workers(workers)
    n = workers or os.cpu_count() or 1
    # silence_logs: the workers' warnings about tasks cancelled at Ctrl-C are noise. The
    # scheduler serves its HTTP routes (health, metrics) even without a dashboard: on a
    # free port of 127.0.0.1, not on 8787, which another cluster may hold.
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None, worker_dashboard_address=None,
                      scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
                      silence_logs=logging.ERROR) as cluster:
        with Client(cluster) as c:
            c.register_plugin(EmbeddedWorker(), name="tocopt-embedded-worker")
            yield c


def _ignore_sigint() -> None:
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


try:
    from distributed.diagnostics.plugin import WorkerPlugin as _WorkerPlugin
except ImportError:  # pragma: no cover - distributed is a dependency
    _WorkerPlugin = object


class HeartbeatAtClose(logging.Filter):
    """Drops an embedded cluster's worker's "Failed to communicate with scheduler during
    heartbeat" record. Its scheduler lives in the client's process, so it goes away only
    when that process closes the cluster (at the end, or at Ctrl-C); a heartbeat that
    races the close is not an error of the run, and its traceback on stderr would read as
    one."""

    MESSAGE = "Failed to communicate with scheduler during heartbeat"

    def filter(self, record: logging.LogRecord) -> bool:
        return not record.getMessage().startswith(self.MESSAGE)


class EmbeddedWorker(_WorkerPlugin):
    """Workers of an embedded cluster ignore Ctrl-C: the terminal sends SIGINT to the whole
    process group, and the client, which owns the cluster, stops it (each worker would
    otherwise print a KeyboardInterrupt traceback); and they keep quiet about a heartbeat
    that meets the scheduler closing (:class:`HeartbeatAtClose`). Also applied to
    workers the nanny restarts."""

    def setup(self, worker) -> None:
        _ignore_sigint()
        log = logging.getLogger("distributed.worker")
        if not any(isinstance(f, HeartbeatAtClose) for f in log.filters):
            log.addFilter(HeartbeatAtClose())


def nworkers(client) -> int:
    """The client's worker threads (at least 1)."""
    try:
        return max(1, sum(client.nthreads().values()))
    except Exception:  # pragma: no cover - a scheduler without workers yet
        return 1

