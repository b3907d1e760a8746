"""The arm: the robot read from its URDF (with tocopt's own checks), its continuous dynamics,
and the integration of one control interval with its exact Jacobians."""
