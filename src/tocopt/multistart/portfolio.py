"""Several starts of one solve: run each, give up the slow ones for the restarts, resume
the best abandoned one where needed, and keep the best answer.

The decisions are the pure functions of :mod:`tocopt.multistart.policy`; where the starts
run (here one after another, or in processes of their own) is :mod:`tocopt.multistart.pool`'s.
"""

from __future__ import annotations

import logging
import time
from dataclasses import replace

from tocopt.multistart import starts as _starts
from tocopt.multistart.policy import RESUME_BELOW, resume_choice
from tocopt.solver.settings import SolverSettings
from tocopt.solver.solution import Solution, StartRecord, Status
from tocopt.solver.loop import SolverRun
from tocopt.multistart.pool import make_pool

__all__ = ["run_portfolio"]

log = logging.getLogger(__name__)
log.addHandler(logging.NullHandler())


def run_portfolio(problem, settings: SolverSettings, guesses, spare=()) -> Solution:
    """Run one whole solve from each ``(name, (U, dt))`` of ``guesses``; keep the best.
    ``spare``: the names of the restarts.

    A start still far from the goal after ``settings.abandon_after`` iterations is
    abandoned unless it is the only one (:func:`far_from_goal`); each
    abandonment queues the next of ``spare`` (the restarts). If no start converged, the
    abandoned one with the smallest J goes on where it stopped (:meth:`SolverRun.resume`),
    its iterations counting on, to the iteration limit; so does one whose iterate's t_f
    was more than ``RESUME_BELOW`` (1 %) under the best converged t_f
    (:func:`resume_choice`).

    Best: the converged start with the smallest t_f; if none converged, the one whose
    re-simulated final state is nearest the goal. A lone start that ran to its end is
    returned as it is (no records). The starts run one after another, or up to
    ``settings.workers`` at once in processes of their own (:mod:`tocopt.multistart.pool`:
    the same runs, decided here alike); an interrupt ends the remaining ones, and the
    best of those that ran is returned (every running start hands back its best
    iterate).
    """
    t0 = time.perf_counter()
    queue, spare = list(guesses), list(spare)
    runs: list[list] = []  # [name, solution, abandoned] in launch order (None: running)

    def make_solver(run_settings, after, name):
        return SolverRun(problem, run_settings, abandon_after=after,
                         on_goal=_starts.is_on_goal(name), start=name)

    pool = make_pool(make_solver, problem, settings.workers, len(guesses))
    interrupted = False

    def ended(index, sol, gone):
        runs[index][1:] = [sol, gone]
        log.info("start %s: %s, t_f %.6f s, %d iterations%s", runs[index][0], sol.status.value,
                 sol.t_final, sol.iterations, " (abandoned)" if gone else "")
        return sol.status is Status.INTERRUPTED

    try:
        try:
            while (queue or pool.busy) and not interrupted:
                while queue and pool.free:
                    name, (U0, dt0) = queue.pop(0)
                    # a lone start is never abandoned: there would be nothing else to try
                    after = settings.abandon_after if (queue or spare or runs) else 0
                    runs.append([name, None, False])
                    pool.launch(len(runs) - 1, settings, U0, dt0, after, name)
                index, sol, gone = pool.next()
                interrupted = ended(index, sol, gone)
                if interrupted:
                    break
                if spare and gone:
                    name = spare.pop(0)
                    queue.append((name, _starts.check_guess(problem, _starts.make_start(problem, name))))
            resumed = False
            while not interrupted:
                # a resumed start is no longer abandoned: each is resumed at most once
                i = resume_choice([(gone, s.converged, s.t_final, s.history[-1].J)
                                   for _, s, gone in runs], RESUME_BELOW, resumed)
                if i is None:
                    break
                log.info("resuming %s where it was abandoned (t_f %.6f s)", runs[i][0],
                         runs[i][1].t_final)
                pool.resume(i, settings)
                resumed = True
                interrupted = ended(*pool.next())
        except KeyboardInterrupt:
            # this process was interrupted while its starts ran elsewhere: theirs too
            for index, sol, gone in pool.interrupt():
                ended(index, sol, gone)
            interrupted = True
    finally:
        pool.close()
    runs = [r for r in runs if r[1] is not None]
    if not runs:
        raise KeyboardInterrupt
    if len(runs) == 1:
        return runs[0][1]
    records = tuple(StartRecord(name, s.status, s.t_final, s.iterations, s.wall_time, gone)
                    for name, s, gone in runs)

    def key(item):
        _, s, _ = item
        return (0, s.t_final) if s.converged else (1, s.final_state_error.max, s.t_final)

    name, best, _ = min(runs, key=key)
    return replace(best, starts=records, wall_time=time.perf_counter() - t0,
                   initial_guess={**best.initial_guess, "start": name})
