"""The paper's 2-DOF case on the planar two-link arm of tocopt/robots/two_link.urdf (the URDF's
comment block documents the arm): from (0, 0) to (90, 0) deg, N = 20, dt in
[0.005, 0.15] s (paper: t_f = 0.389 s on its own, unpublished arm).

    python examples/two_link.py [OUTPUT_FOLDER]
"""

import sys
import tempfile
from pathlib import Path

import tocopt
from tocopt.problem.paper_cases import EXAMPLES, ROBOTS_DIR, example_problem
from tocopt.viz import write_outputs

urdf = ROBOTS_DIR / EXAMPLES["2dof"]["urdf"]
if not urdf.is_file():
    print(f"skipped: {urdf} does not exist, so the 2-DOF case cannot be solved")
    sys.exit(0)

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="tocopt-2dof-"))

problem = example_problem("2dof")
solution = tocopt.solve(problem)
print(solution.summary())

# result.json, result.csv, the three plots and replay.html, as `tocopt solve` writes them
write_outputs(solution, out)
print(f"written to {out}")
