"""The optimiser: the solve() entry point, its settings, the result and its status, the
stopping rules, and the steps (gradient, conjugate gradients, line search, Gauss-Newton,
Newton, the interior-point QP)."""
