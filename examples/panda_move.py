"""A Franka Panda (example-robot-data, fingers locked: 7 joints) moving from its "ready"
pose by 1, 0.5 and 0.5 rad on joints 1, 2 and 4, rest to rest, with the torque limits
of its URDF (87 N m on these joints).

The example-robot-data URDFs have no damping; a viscous friction of 0.1 N m s/rad on
every joint is added (``friction=0.1``): the Panda's light wrist makes larger values stiff
for the fixed-step integrator. The URDF's joint ranges and speed limits (2.175-2.61
rad/s) are enforced, as by default (``state_limits=False`` for torque bounds only).

    python examples/panda_move.py [OUTPUT_FOLDER]
"""

import sys
import tempfile
from pathlib import Path

import numpy as np

import tocopt
from tocopt.viz import write_outputs

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="tocopt-panda-"))

robot = tocopt.Robot.from_example_robot_data("panda", friction=0.1)
q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])  # rad, the "ready" pose
qf = q0 + np.array([1.0, 0.5, 0.0, 0.5, 0.0, 0.0, 0.0])
problem = tocopt.TimeOptimalProblem(robot, q0, qf, N=10, dt_bounds=(0.005, 0.25))
solution = tocopt.solve(problem, tocopt.SolverSettings(max_iterations=150))
print(solution.summary())

# result.json, result.csv, the three plots and replay.html, as `tocopt solve` writes them
write_outputs(solution, out)
print(f"written to {out}")
