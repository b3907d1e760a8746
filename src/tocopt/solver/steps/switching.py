"""The switching rule between conjugate gradients and Gauss-Newton (section 3).

Start with n_CG CG iterations; then Gauss-Newton until a step ``|alpha dp_GN| < tol``;
then n_CG CG iterations: if all of them have ``|alpha dp_CG| <= tol`` the solve
terminates, otherwise it goes back to Gauss-Newton. ``method='cg'`` and ``method='gn'``
run one method alone: CG terminates after n_CG consecutive small steps, Gauss-Newton after
one small step.
"""

from __future__ import annotations

from tocopt.options import SolverMethod


class SwitchingRule:
    """Which method runs next, and when to stop.

    Parameters
    ----------
    method : {'switching', 'cg', 'gn'}
    n_cg : int
    tol : float
    start_with_cg : bool
        Begin with the n_CG initial CG iterations (the paper) or go straight to
        Gauss-Newton (a warm restart).
    skip_repeats : bool
        A CG iteration that took no step at all (its line search found no decrease) ends
        its run of CG iterations as if the rest had been taken: they would start from
        the same point along the same direction (eq. 12 gives twice the steepest-descent
        direction there, and the line searches scale with it) and repeat it exactly.
        False counts them one by one, as the paper does.
    """

    def __init__(self, method: str, n_cg: int, tol: float, start_with_cg: bool = True,
                 skip_repeats: bool = False) -> None:
        self.method_kind = method
        self.skip_repeats = skip_repeats
        self.n_cg = n_cg
        self.tol = tol
        self.terminated = False
        self._count = 0
        self._all_small = True
        if method == SolverMethod.GN:
            self.mode, self.phase = "GN", "gn"
        elif method == SolverMethod.CG:
            self.mode, self.phase = "CG", "cg-only"
        else:
            self.mode = "CG" if start_with_cg else "GN"
            self.phase = "initial" if start_with_cg else "gn"

    @property
    def current(self) -> str:
        """``'CG'`` or ``'GN'``: the method of the next iteration."""
        return self.mode

    def report(self, step: float, stationary: bool = False) -> None:
        """Record the norm of the step just taken and decide what comes next.

        ``stationary`` marks a Gauss-Newton iteration whose model predicts no meaningful
        decrease of J: it counts as a small step.
        """
        small_cg = step <= self.tol
        repeats = self.skip_repeats and step == 0.0
        if self.phase == "gn":
            if step < self.tol or stationary:
                if self.method_kind == SolverMethod.GN:
                    self.terminated = True
                else:
                    self.mode, self.phase, self._count, self._all_small = "CG", "check", 0, True
            return
        if self.phase == "cg-only":
            self._count = self._count + 1 if small_cg else 0
            if self._count >= self.n_cg or repeats:
                self.terminated = True
            return
        self._count += 1
        if self.phase == "initial":
            if self._count >= self.n_cg or repeats:
                self.mode, self.phase = "GN", "gn"
            return
        # phase == "check": the n_CG CG iterations after Gauss-Newton
        self._all_small = self._all_small and small_cg
        if self._count >= self.n_cg or repeats:
            if self._all_small:
                self.terminated = True
            else:
                self.mode, self.phase = "GN", "gn"
