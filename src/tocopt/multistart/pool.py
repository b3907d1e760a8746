"""Where the starts of a multi-start solve run: in this process one after another, or up
to ``SolverSettings.workers`` at once, each in a forked process of its own.

Both pools have the same three calls, so that the portfolio's decisions
(:func:`tocopt.multistart.portfolio.run_portfolio`: which start to abandon, which restart to queue, which
abandoned start to resume) are made by one loop on the same information either way:

- ``launch(index, settings, U0, dt0, after, name)``: start run ``index``;
- ``next()``: ``(index, solution, abandoned)`` of a run that ended (the inline pool runs
  the one launched now);
- ``resume(index, settings)``: go on with an abandoned run where it stopped (its solver
  state is kept: in this process, or by its process, which waits for the word).

The same runs are made, decided alike, and recorded in the same order, so a solve with
several workers returns what it returns with one, but for one thing: the Gauss-Newton
QP's proxsuite fallback does not answer a QP the same way twice (see
:class:`tocopt.solver.steps.gauss_newton.GaussNewtonQP`), and over a long run such a
difference can grow (``benchmarks/parallel_starts.py`` counts the moves where it did).

The processes are forked (no pickling of the problem, ~15 ms each) and put in a process
group of their own, so that a Ctrl-C in the terminal reaches this process only: an
interrupt here (a ``KeyboardInterrupt``, which the command line also makes of SIGTERM
and SIGHUP) is passed on to every running start as SIGINT, and each returns its best
iterate with status ``interrupted``, as the inline run would. A process exits when its
start has ended and is not abandoned, when told to, and by itself within 0.2 s of this
process going away in any way (it watches its parent's pid), so no start outlives the
solve. Where fork is not available, in a daemonic process (a Dask or multiprocessing
worker, which may not have children) and off the main thread (a threaded Dask worker),
the inline pool is used.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.connection
import os
import signal
import sys
import threading
import time
from dataclasses import replace
from typing import Callable

__all__ = ["InlinePool", "ProcessPool", "make_pool"]

#: how long the starts get to hand back their interrupted iterates [s]
INTERRUPT_GRACE = 30.0


class InlinePool:
    """The runs one after another in this process. ``make_solver(settings, after,
    name)`` builds a :class:`tocopt.solver.loop.SolverRun` for the start ``name``."""

    def __init__(self, make_solver: Callable):
        self._make = make_solver
        self._pending = None
        self._solvers: dict = {}  # index -> the solver of an abandoned run

    @property
    def busy(self) -> bool:
        return self._pending is not None

    @property
    def free(self) -> bool:
        return self._pending is None

    def launch(self, index, settings, U0, dt0, after, name) -> None:
        self._pending = (index, settings, (after, name, U0, dt0))

    def resume(self, index, settings) -> None:
        self._pending = (index, settings, None)

    def next(self):
        index, settings, start = self._pending
        self._pending = None
        if start is None:
            solver = self._solvers.pop(index)
            sol = solver.resume(settings)
        else:
            after, name, U0, dt0 = start
            solver = self._make(settings, after, name)
            sol = solver.run(U0, dt0)
        if solver.abandoned:
            self._solvers[index] = solver  # only an abandoned run can be resumed
        return index, sol, solver.abandoned

    def interrupt(self):
        return []

    def close(self) -> None:
        self._solvers.clear()


def _watch_parent(parent: int) -> None:
    """Exit this process within 0.2 s of its parent's end (it is then re-parented)."""
    while os.getppid() == parent:
        time.sleep(0.2)
    os._exit(0)


def _child(conn, parent, problem, make, settings, U0, dt0, after, name) -> None:
    """The body of a start's process: run, send, and for an abandoned run wait for
    ``("resume", settings)`` or ``("quit",)``."""
    os.setpgrp()  # the terminal's signals go to the parent, which passes them on
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()

    def once(signum, frame):
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second one must not break the wrap-up
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, once)
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_DFL)  # the parent's handlers are not ours
    try:
        solver = make(settings, after, name)
        sol = solver.run(U0, dt0)
        while True:
            conn.send(("done", _lean(sol, problem), solver.abandoned))
            if not solver.abandoned:
                break
            message = conn.recv()
            if message[0] != "resume":
                break
            sol = solver.resume(message[1])
    except EOFError:
        pass  # the parent is gone
    except BaseException as exc:  # a bug: the parent raises it
        try:
            conn.send(("error", exc, False))
        except Exception:
            conn.send(("error", RuntimeError(f"{type(exc).__name__}: {exc}"), False))
    finally:
        conn.close()
        for stream in (sys.stdout, sys.stderr):  # a callback's prints
            try:
                stream.flush()
            except Exception:
                pass
        os._exit(0)  # no atexit handlers of the parent's (they belong to it)


def _lean(sol, problem):
    """``sol`` without its problem where it is the parent's own (the forked copy): the
    parent puts its object back (:meth:`ProcessPool.next`); a refined problem goes whole."""
    return replace(sol, problem=None) if sol.problem is problem else sol


class ProcessPool:
    """Up to ``workers`` runs at once, each in a forked process."""

    def __init__(self, make_solver: Callable, problem, workers: int):
        self._make = make_solver
        self._problem = problem
        self._workers = int(workers)
        self._ctx = multiprocessing.get_context("fork")
        self._running: dict = {}  # conn -> (index, process)
        self._idle: dict = {}  # index -> (conn, process): an abandoned run, waiting

    @property
    def busy(self) -> bool:
        return bool(self._running)

    @property
    def free(self) -> bool:
        return len(self._running) < self._workers

    def launch(self, index, settings, U0, dt0, after, name) -> None:
        mine, theirs = self._ctx.Pipe()
        proc = self._ctx.Process(
            target=_child, daemon=True, name=f"tocopt-start-{index}",
            args=(theirs, os.getpid(), self._problem, self._make, settings, U0, dt0, after,
                  name))
        proc.start()
        theirs.close()
        self._running[mine] = (index, proc)

    def resume(self, index, settings) -> None:
        conn, proc = self._idle.pop(index)
        conn.send(("resume", settings))
        self._running[conn] = (index, proc)

    def _receive(self, conn):
        index, proc = self._running.pop(conn)
        try:
            kind, sol, abandoned = conn.recv()
        except EOFError:
            proc.join(1.0)
            raise RuntimeError(f"the process of start {index} ended without an answer "
                               f"(exit code {proc.exitcode})") from None
        if kind == "error":
            if isinstance(sol, KeyboardInterrupt):  # interrupted before its first iterate
                raise RuntimeError(f"start {index} was interrupted before it had an iterate")
            raise sol
        if sol.problem is None:
            sol = replace(sol, problem=self._problem)
        if abandoned:
            self._idle[index] = (conn, proc)
        else:
            conn.close()
            proc.join(5.0)
        return index, sol, abandoned

    def next(self):
        ready = multiprocessing.connection.wait(list(self._running))
        return self._receive(ready[0])

    def interrupt(self):
        """Pass the interrupt on to every running start and collect what each hands
        back: ``[(index, solution, abandoned), ...]``."""
        for _, proc in self._running.values():
            try:
                os.kill(proc.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
        ended = []
        try:
            while self._running:
                ready = multiprocessing.connection.wait(list(self._running), INTERRUPT_GRACE)
                if not ready:
                    break
                try:
                    ended.append(self._receive(ready[0]))
                except RuntimeError:
                    pass
        except KeyboardInterrupt:
            pass  # a second interrupt: what came back is all there is
        return ended

    def close(self) -> None:
        for conn, proc in self._idle.values():
            try:
                conn.send(("quit",))
            except OSError:
                pass
            conn.close()
        for conn, (_, proc) in self._running.items():
            conn.close()
        for _, proc in list(self._idle.values()) + list(self._running.values()):
            proc.join(2.0)
            if proc.is_alive():
                proc.kill()
                proc.join()
        self._idle.clear()
        self._running.clear()


def make_pool(make_solver: Callable, problem, workers: int, starts: int):
    """A :class:`ProcessPool` where ``workers`` > 1, there are several starts, fork is
    available, this process may have children and this is its main thread (a fork from
    another thread could copy a lock another thread holds, and only the main thread
    receives the interrupt to pass on); else an :class:`InlinePool`."""
    if (workers > 1 and starts > 1 and sys.platform != "win32"
            and "fork" in multiprocessing.get_all_start_methods()
            and not multiprocessing.current_process().daemon
            and threading.current_thread() is threading.main_thread()):
        return ProcessPool(make_solver, problem, min(workers, starts))
    return InlinePool(make_solver)
