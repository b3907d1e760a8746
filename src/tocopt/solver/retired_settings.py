"""Settings that no longer exist, and what took their place.

A script that still passes one gets an :class:`tocopt.InputError` naming the replacement,
before any work. Result files written with them still load: a result's ``settings`` are
read back as the plain record they were written as (:func:`tocopt.load`), retired fields
included.
"""

from __future__ import annotations

import functools

from tocopt.errors import InputError

__all__ = ["RETIRED", "refuse_retired", "refusing_retired"]

_NEWTON = "tocopt.solver.steps.newton"
_GN = "tocopt.solver.steps.gauss_newton"
_STOP = "tocopt.solver.stopping"

#: class name -> {retired field: what replaced it}
RETIRED: dict[str, dict[str, str]] = {
    "GaussNewtonSettings": {
        "qp_eps_abs": f"proxsuite's accuracy is fixed at 1e-9 ({_GN}.QP_EPS_ABS)",
        "qp_max_iter": f"proxsuite's iteration limit is fixed at 500 ({_GN}.QP_MAX_ITER)",
        "ip_tol": f"the interior point's certificate is fixed at 1e-9 |J| ({_GN}.IP_TOL)",
        "ip_max_iter": f"the interior point's cap is fixed at 60 iterations ({_GN}.IP_MAX_ITER)",
        "reduced_share": f"the reduced QP's share is fixed at 1e-3 ({_GN}.REDUCED_SHARE)",
        "second_order_correction": "the Gauss-Newton step's second-order correction was "
                                   "removed (it was off by default); the Newton step keeps "
                                   f"its own ({_NEWTON}.NEWTON_CORRECTION)",
        "newton_cut_constrained": f"fixed at 0.1 ({_NEWTON}.NEWTON_CUT_CONSTRAINED)",
        "newton_reach": f"fixed at 100 tolerances ({_NEWTON}.NEWTON_REACH)",
        "newton_far_after": f"fixed at 100 iterations ({_NEWTON}.NEWTON_FAR_AFTER)",
        "newton_correction": f"always on ({_NEWTON}.NEWTON_CORRECTION)",
        "newton_box_retries": f"fixed at 3 ({_NEWTON}.NEWTON_BOX_RETRIES)",
        "newton_restoration": f"fixed at 8 steps ({_NEWTON}.NEWTON_RESTORATION)",
        "newton_share": f"fixed at 1e-6 ({_NEWTON}.NEWTON_SHARE)",
        "newton_release": f"fixed at 1e-6 ({_NEWTON}.NEWTON_RELEASE)",
        "newton_reuse": f"fixed at 10 iterations ({_NEWTON}.NEWTON_REUSE)",
    },
    "SwitchingSettings": {
        "stationarity_eps": f"fixed at 1e-3 ({_STOP}.STATIONARITY_EPS)",
        "stall_rtol": f"fixed at 1e-5 of J ({_STOP}.STALL_RTOL); stall_window stays",
    },
    "StoppingSettings": {
        "refine_gap": f"fixed at half the tolerance ({_STOP}.REFINE_GAP)",
        "dt_max_rtol": f"fixed at 1e-9 ({_STOP}.DT_MAX_RTOL)",
    },
    "SolverSettings": {
        "second_opinion": "removed (it was off by default); for another start's opinion "
                          "pass several starts, e.g. starts=2",
        "resume_below": "fixed at 1 % (tocopt.multistart.policy.RESUME_BELOW)",
    },
}


def refuse_retired(class_name: str, fields) -> None:
    """Raise InputError if ``fields`` (names passed to ``class_name``) holds a retired one."""
    retired = RETIRED.get(class_name, {})
    for name in fields:
        if name in retired:
            raise InputError(f"{class_name}({name}=...) is no longer a setting: "
                             f"{retired[name]}; remove it")


def refusing_retired(cls):
    """Class decorator: the dataclass ``cls`` refuses its retired fields by name."""
    init = cls.__init__

    @functools.wraps(init)
    def __init__(self, *args, **kwargs):
        refuse_retired(cls.__name__, kwargs)
        init(self, *args, **kwargs)

    cls.__init__ = __init__
    return cls
