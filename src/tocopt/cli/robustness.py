"""``tocopt robustness``: a result's motion on perturbed models, open loop and with feedback.

::

    tocopt robustness RESULT [--samples 100] [--mass-error 0.05] [--friction-error 0.2]
                      [--torque-noise 0] [--seed 0] [--tolerance 0.01] [--feedback-rate HZ]
                      [--workers K] [--out DIR]

Prints the distribution of the final-state error (median, 95th percentile, worst) and the
share of runs within the tolerance, open loop and with the LQR gains. With ``--out DIR``
it also writes ``robustness.json`` and ``robustness.png`` there. Exit codes: 0 done; 2
bad arguments or result (nothing run); 130 Ctrl-C.
"""

from __future__ import annotations

import sys
from pathlib import Path

from tocopt.cli.terminal import say

__all__ = ["add_parsers", "run", "progress_line"]

#: Runs from which a progress line is shown (on a terminal only).
PROGRESS_FROM = 10


def add_parsers(sub) -> None:
    """Add the ``robustness`` sub-command to the ``tocopt`` parser."""
    r = sub.add_parser("robustness", help="re-simulate a result on perturbed models, open loop "
                       "and with feedback gains")
    r.add_argument("result", metavar="RESULT", help="a result file written by tocopt solve")
    r.add_argument("--samples", type=int, default=100, metavar="S", help="perturbed models (default 100)")
    r.add_argument("--mass-error", type=float, default=0.05, metavar="E",
                   help="link masses and inertias scaled by factors in 1 +- E (default 0.05)")
    r.add_argument("--friction-error", type=float, default=0.2, metavar="E",
                   help="friction scaled by factors in 1 +- E (default 0.2)")
    r.add_argument("--torque-noise", type=float, default=0.0, metavar="S",
                   help="Gaussian torque error per interval, standard deviation as a share of "
                   "half the torque range (default 0)")
    r.add_argument("--seed", type=int, default=0, metavar="K", help="seed of every draw (default 0)")
    r.add_argument("--tolerance", type=float, default=0.01, metavar="T",
                   help="a run reaches the goal within T rad and T rad/s (default 0.01)")
    r.add_argument("--feedback-rate", type=float, default=None, metavar="HZ",
                   help="run the feedback at this rate (default: at the control switches)")
    r.add_argument("--workers", type=int, default=None, metavar="K",
                   help="processes (default: one per core; 1: in this process)")
    r.add_argument("--out", metavar="DIR", default=None,
                   help="write robustness.json and robustness.png into DIR")


def progress_line():
    """A progress callback writing one overwritten line, or None off a terminal."""
    if not sys.stderr.isatty():
        return None

    def show(done: int, total: int) -> None:
        end = "\n" if done == total else ""
        sys.stderr.write(f"\rrobustness: {done}/{total} models{end}")
        sys.stderr.flush()

    return show


def run(args) -> int:
    """Run ``tocopt robustness``; the arguments and the output folder are checked first."""
    import json

    from tocopt.io.atomic import atomic_write
    from tocopt.errors import InputError
    from tocopt.execution.robustness import robustness
    from tocopt.cli.exit_codes import EXIT_OK
    from tocopt.io.reading import load

    out = None
    if args.out is not None:
        from tocopt.execution.export import check_target

        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise InputError(f"the output folder '{out}' is an existing file; give a folder (--out DIR)")
        for name in ("robustness.json", "robustness.png"):
            check_target(out / name)
    solution = load(args.result)
    if not solution.converged:
        say(f"tocopt: warning: {args.result} is {solution.status.value}, not converged: the "
            "nominal motion itself misses the goal")
    progress = progress_line() if args.samples >= PROGRESS_FROM else None
    report = robustness(solution, samples=args.samples, mass_error=args.mass_error,
                        friction_error=args.friction_error, torque_noise=args.torque_noise,
                        seed=args.seed, tolerance=args.tolerance, workers=args.workers,
                        feedback_rate_hz=args.feedback_rate, progress=progress)
    print(report.summary())
    if out is not None:
        from tocopt.viz.robustness import save_robustness_plot

        data = report.to_dict()
        data["result"] = str(args.result)
        data["torque_margin"] = solution.problem.torque_margin
        written = [atomic_write(out / "robustness.json",
                                lambda f: json.dump(data, f, indent=1, allow_nan=False))]
        robot = solution.problem.robot
        title = (f"{robot.name}: t_f = {solution.t_final:.4f} s, torque margin "
                 f"{100 * solution.problem.torque_margin:g} %, masses +-{100 * args.mass_error:g} %, "
                 f"friction +-{100 * args.friction_error:g} %")
        written.append(save_robustness_plot(report, out / "robustness.png", title=title))
        print(f"written to {out}/: {', '.join(Path(p).name for p in written)}")
    return EXIT_OK
