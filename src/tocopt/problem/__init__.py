"""The problem: start, goal, grid and bounds (time_optimal), the obstacles of a scene, and the
constraints along the motion (joint ranges, joint speeds, clearance)."""
