"""The lifted (multiple-shooting) SQP method of :func:`tocopt.solve`
(``SolverSettings(method="lifted")``).

The node states x_1 .. x_{N-1} are iterated together with the controls and dt; each
interval is still the exact zero-order-hold flow of the problem's integrator. The defects
between the intervals and the goal ``x_N = x_f`` are linearised equality constraints of
each step's QP, which is condensed back to the size of the single-shooting one
(:mod:`~tocopt.solver.lifted.condensing`) and globalised by an exact-penalty merit
(:mod:`~tocopt.solver.lifted.merit`). :class:`~tocopt.solver.lifted.run.LiftedRun` is
the loop.
"""
