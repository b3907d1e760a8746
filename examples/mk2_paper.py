"""The paper's 5-DOF case: the Eshed MK2 from q = 0 to (90, -90, 90, 0, 0) deg, N = 20,
dt in [0.005, 0.25] s, starting from u = 0, dt = dt_min (paper: t_f = 0.56 s).

    python examples/mk2_paper.py [OUTPUT_FOLDER]

Writes result.json, result.csv, controls.png, positions.png, velocities.png and
replay.html into OUTPUT_FOLDER (default: a new temporary folder).
"""

import sys
import tempfile
from pathlib import Path

import tocopt
from tocopt.problem.paper_cases import example_problem
from tocopt.viz import write_outputs

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="tocopt-mk2-"))

problem = example_problem("mk2")
solution = tocopt.solve(problem)
print(solution.summary())

# result.json, result.csv, the three plots and replay.html, as `tocopt solve` writes them
write_outputs(solution, out)
print(f"written to {out}")
