"""A UR5 reaching over a box on its table: the move of examples/ur5_move.py (torque
bounds only, N = 10), whose time-optimal motion dips the wrist into the box, solved
again with a 2 cm clearance to it.

    python examples/ur5_obstacle.py [OUTPUT_FOLDER]

Prints both t_f and the closest approach of each motion (DOP853, 20 samples per
interval), and writes into OUTPUT_FOLDER the result files of the avoiding motion (as
`tocopt solve` does; replay.html shows the box and the closest approach) and
clearance.png, the closest distance to the box over time for both motions. Takes a few
minutes.
"""

import sys
import tempfile
from pathlib import Path

import numpy as np

import tocopt
from tocopt.io.atomic import atomic_write
from tocopt.viz import write_outputs
from tocopt.viz.obstacles import clearance_profile, plot_clearance

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="tocopt-obstacle-"))

robot = tocopt.Robot.from_example_robot_data("ur5", friction=0.5)
q0 = np.array([0.0, -1.2, 1.2, 0.0, 0.0, 0.0])  # rad
qf = q0 + np.array([1.0, -0.8, 0.8, 0.0, 0.0, 0.0])
scene = tocopt.Scene([tocopt.Obstacle.box("box", (0.25, 0.25, 0.3), xyz=(0.24, 0.14, 0.0))])
settings = tocopt.SolverSettings(max_iterations=150)

free = tocopt.solve(tocopt.TimeOptimalProblem(robot, q0, qf, N=10, state_limits=False), settings)
problem = tocopt.TimeOptimalProblem(robot, q0, qf, N=10, state_limits=False, scene=scene,
                                    clearance=0.02)
solution = tocopt.solve(problem, settings)
kind = problem.constraints()[-1]
t_free, d_free = clearance_profile(free, kind)
t_sol, d_sol = clearance_profile(solution)
print(f"without the box: t_f = {free.t_final:.6f} s, closest distance {1000 * d_free.min():.1f} mm")
print(f"with the box:    t_f = {solution.t_final:.6f} s ({solution.status.value}), "
      f"{solution.clearance.line()}")

write_outputs(solution, out)
fig = plot_clearance([(f"time-optimal, no obstacle (t_f = {free.t_final:.4f} s)", t_free, d_free),
                      (f"with the box, 2 cm clearance (t_f = {solution.t_final:.4f} s)", t_sol, d_sol)],
                     0.02)
atomic_write(out / "clearance.png", lambda f: fig.savefig(f, format="png", dpi=120), binary=True)
print(f"written to {out}")
