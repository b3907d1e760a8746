"""Obstacles: the cost of clearance constraints, in one run.

The UR5 move of examples/ur5_move.py (state_limits=False, N = 10) reaching over a box on
its table (the case of tests/test_obstacles_solve.py), against the same move without
the box and with a box out of reach. Prints per solve: t_f, iterations, wall time, time
per iteration, and the share of the wall time spent in the distance queries (the
clearance kind's values and Jacobians: coal plus Pinocchio kinematics); then the broad
phase on the dense states of the result: pairs removed by the bounding spheres and the
query time with and without it.

    python benchmarks/obstacles.py [--penalty]

``--penalty`` adds the box case with the clearance rows left out of the QP (only the
merit's price on their violation: a penalty method).

Figures are ratios measured in the same run; the machine is named on the first line.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _machine import cpu_model  # noqa: E402

import tocopt  # noqa: E402
from tocopt.problem.constraints import Clearance  # noqa: E402
from tocopt.problem.scene import Obstacle, Scene  # noqa: E402

Q0 = np.array([0.0, -1.2, 1.2, 0.0, 0.0, 0.0])
QF = Q0 + np.array([1.0, -0.8, 0.8, 0.0, 0.0, 0.0])
BOX = Scene([Obstacle.box("box", (0.25, 0.25, 0.3), xyz=(0.24, 0.14, 0.0))])
FAR = Scene([Obstacle.box("far", (0.3, 0.3, 0.3), xyz=(2.5, 0.0, 0.5))])


class _Timed:
    """Wraps Clearance.values / state_jacobian with a wall-clock counter."""

    def __init__(self):
        self.seconds = 0.0
        self._orig = (Clearance.values, Clearance.state_jacobian)
        timed = self

        def values(self, X, exact=False):
            t = time.perf_counter()
            try:
                return timed._orig[0](self, X, exact)
            finally:
                timed.seconds += time.perf_counter() - t

        def state_jacobian(self, X):
            t = time.perf_counter()
            try:
                return timed._orig[1](self, X)
            finally:
                timed.seconds += time.perf_counter() - t

        Clearance.values, Clearance.state_jacobian = values, state_jacobian

    def restore(self):
        Clearance.values, Clearance.state_jacobian = self._orig


def main() -> None:
    print(f"tocopt obstacles benchmark on {cpu_model()}")
    robot = tocopt.Robot.from_example_robot_data("ur5", friction=0.5)
    settings = tocopt.SolverSettings(max_iterations=150)
    rows = []
    cases = [("no obstacle", None), ("box out of reach", FAR), ("box on the table", BOX)]
    if "--penalty" in sys.argv:
        cases.append(("box, penalty only", BOX))
    for label, scene in cases:
        kw = {} if scene is None else dict(scene=scene, clearance=0.02)
        problem = tocopt.TimeOptimalProblem(robot, Q0, QF, N=10, state_limits=False, **kw)
        if "penalty" in label:
            # the rows never enter the QP: only the merit's quadratic price on the
            # violation (a penalty function, as the paper suggests) keeps the box away
            problem.clearance_constraint.near[:] = -np.inf
            problem.clearance_constraint.tight[:] = -np.inf
        timer = _Timed()
        try:
            sol = tocopt.solve(problem, settings)
        finally:
            timer.restore()
        rep = sol.clearance
        rows.append((label, sol, timer.seconds, rep))
        kind = problem.clearance_constraint
        counts = dict(kind.counts) if kind is not None else {}
        print(f"{label:18s} {sol.status.value:10s} t_f = {sol.t_final:.6f} s  iterations {sol.iterations:3d}"
              f"  wall {sol.wall_time:7.2f} s  per iteration {sol.wall_time / max(sol.iterations, 1):.3f} s"
              f"  distance queries {timer.seconds / sol.wall_time:6.1%} of the wall time"
              + (f"  ({counts['states']} states, {counts['pairs']} pair queries, "
                 f"{counts['culled']} answered by the spheres)" if counts else ""))
        if rep is not None:
            print(f"{'':18s} {rep.line()}")
    base = rows[0][1]
    for label, sol, _, _ in rows[1:]:
        print(f"{label}: t_f / t_f(no obstacle) = {sol.t_final / base.t_final:.6f}, "
              f"time per iteration ratio {sol.wall_time / sol.iterations / (base.wall_time / base.iterations):.1f}")

    # the broad phase on the dense motion of the result, with the cell of examples/
    sol = rows[2][1]
    _, _, X = sol.problem.resimulate(sol.controls, sol.dt, dense_points=20)
    cell = Scene.from_file(Path(__file__).parents[1] / "examples" / "cell.yaml")
    for name, scene, selfc in (("box", BOX, False), ("examples/cell.yaml + self-collision", cell, True)):
        kind = Clearance(robot, scene, 0.02, self_collision=selfc, srdf=None if not selfc else
                         str(Path(robot.urdf_path).parents[1] / "srdf" / "ur5.srdf"))
        timings = {}
        for bp in (True, False):
            kind.broad_phase = bp
            kind.counts = {"pairs": 0, "culled": 0, "states": 0}
            t = time.perf_counter()
            kind.values(X)
            timings[bp] = time.perf_counter() - t
        kind.broad_phase = True
        kind.counts = {"pairs": 0, "culled": 0, "states": 0}
        kind.values(X)
        c = kind.counts
        print(f"broad phase, {name}: {kind.rows} pairs x {c['states']} states; bounding spheres "
              f"remove {c['culled'] / c['pairs']:.1%} of the exact queries; query time with / "
              f"without them {timings[True] / timings[False]:.2f} "
              f"({1e6 * timings[False] / c['states']:.0f} us per state without)")


if __name__ == "__main__":
    main()
