"""``tocopt export``: a result's motion at a controller's rate, for the controller.

::

    tocopt export RESULT --rate 1000 --format csv|parquet|ros [--with-gains] [--force] --out PATH

Exit codes: 0 written; 2 bad arguments (a rate <= 0 or above 1 MHz, a result that is
not converged without --force, a path that cannot be written, a missing or corrupt
result): nothing is written.
"""

from __future__ import annotations

__all__ = ["add_parsers", "run"]


def add_parsers(sub) -> None:
    """Add the ``export`` sub-command to the ``tocopt`` parser."""
    from tocopt.execution.export import FORMATS

    e = sub.add_parser("export", help="write a result's motion at a controller's rate "
                       "(CSV, Parquet, or a ROS JointTrajectory)")
    e.add_argument("result", metavar="RESULT", help="a result file written by tocopt solve")
    e.add_argument("--rate", type=float, required=True, metavar="HZ",
                   help="sample rate [Hz], at most 1e6; every control switch is a sample too")
    e.add_argument("--format", choices=FORMATS, required=True,
                   help="csv or parquet: one row per sample, units in the column names; ros: a "
                   "YAML (JSON for a .json PATH) trajectory_msgs/JointTrajectory")
    e.add_argument("--with-gains", action="store_true",
                   help="also write the feedback gains to PATH's name.gains.ext (the result's "
                   "saved gains, else the default LQR weights)")
    e.add_argument("--force", action="store_true", help="export a result that did not converge")
    e.add_argument("--out", required=True, metavar="PATH", help="the file to write")


def run(args) -> int:
    """Run ``tocopt export``; every check is made before the first file is written."""
    from tocopt.errors import InputError
    from tocopt.execution.export import check_target, gains_path, write_gains, write_samples
    from tocopt.execution.sampling import check_rate
    from tocopt.cli.exit_codes import EXIT_OK
    from tocopt.io.reading import load

    rate = check_rate(args.rate)
    check_target(args.out)
    if args.with_gains:
        check_target(gains_path(args.out))
    solution = load(args.result)
    if not solution.converged and not args.force:
        raise InputError(f"{args.result}: the result is {solution.status.value}, not converged; "
                         "its motion does not reach the goal (add --force to export it anyway)")
    samples = solution.sample(rate)
    names = solution.problem.robot.joint_names
    written = [write_samples(samples, names, args.out, args.format,
                             {"rate_hz": rate, "result": str(args.result),
                              "status": solution.status.value,
                              "torque_margin": solution.problem.torque_margin})]
    if args.with_gains:
        gains = solution.gains
        if gains is None:
            from tocopt.execution.feedback import gains_for

            gains = gains_for(solution.problem, solution.controls, solution.dt)
        written.append(write_gains(gains, solution.dt, names, args.out, args.format))
    print(f"{len(samples.t)} samples at {rate:g} Hz (t_f = {solution.t_final:.6f} s, "
          f"{solution.problem.N} control switches) written to {', '.join(map(str, written))}")
    return EXIT_OK
