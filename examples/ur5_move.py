"""A UR5 (example-robot-data) swinging its first three joints by 1, -0.8 and 0.8 rad,
rest to rest, with the torque limits of its URDF (150 N m on these joints).

The example-robot-data URDFs have no damping; a viscous friction of 0.5 N m s/rad on
every joint is added here (``friction=0.5``) so that the case has the paper's ingredients.
The URDF's joint ranges and speed limits (3.15-3.2 rad/s) are enforced, as by default:
t_f = 0.3535 s, every joint cruising on its speed limit (0.195 s with
``state_limits=False``, whipping the wrists to 44 rad/s). The solve is capped at 150
iterations to stay short; it converges at about 175 (same t_f to 1e-5 s).

    python examples/ur5_move.py [OUTPUT_FOLDER]
"""

import sys
import tempfile
from pathlib import Path

import numpy as np

import tocopt
from tocopt.viz import write_outputs

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="tocopt-ur5-"))

robot = tocopt.Robot.from_example_robot_data("ur5", friction=0.5)
q0 = np.array([0.0, -1.2, 1.2, 0.0, 0.0, 0.0])  # rad
qf = q0 + np.array([1.0, -0.8, 0.8, 0.0, 0.0, 0.0])
problem = tocopt.TimeOptimalProblem(robot, q0, qf, N=10, dt_bounds=(0.005, 0.25))
solution = tocopt.solve(problem, tocopt.SolverSettings(max_iterations=150))
print(solution.summary())

# result.json, result.csv, the three plots and replay.html, as `tocopt solve` writes them
write_outputs(solution, out)
print(f"written to {out}")
