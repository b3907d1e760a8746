"""From a time-optimal solution to a running arm: the motion at a controller's rate
(:mod:`.sampling`), time-varying LQR gains around it (:mod:`.feedback`), and a check of
how the motion lands on perturbed models (:mod:`.robustness`).

The submodules are imported on use, so that ``import tocopt`` stays light.
"""
