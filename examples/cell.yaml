# A UR5 cell for `tocopt solve ur5 ... --scene examples/cell.yaml --clearance 0.02`.
# Lengths in metres, angles in radians, poses in the robot's base frame (z up).
# Every obstacle: a unique name, exactly one shape, and a pose (xyz, and rpy or quat).
obstacles:
  - name: pillar                      # in the way of examples/ur5_move.py's swing
    cylinder: {radius: 0.04, length: 1.2}
    xyz: [0.42, 0.33, 0.6]
  - name: table                       # the arm is mounted on it; the base is left out
    box: [1.2, 1.2, 0.04]             # full side lengths x y z
    xyz: [0.2, 0.0, -0.021]
  - name: lamp
    sphere: 0.06                      # radius
    xyz: [-0.45, -0.45, 0.9]
  - name: rail
    capsule: {radius: 0.02, length: 0.8}   # axis along its own z, turned by rpy
    xyz: [-0.5, 0.0, 0.3]
    rpy: [1.5708, 0, 0]
  - name: fixture                     # a mesh (STL, OBJ or DAE; used by its convex hull)
    mesh: fixture.obj                 # relative to this file
    scale: [0.5, 0.5, 0.5]
    xyz: [-0.55, 0.5, 0.05]
    quat: [0, 0, 0.3826834, 0.9238795]   # x y z w
