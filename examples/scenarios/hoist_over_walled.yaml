# hoist_over in a walled cell: the shared hoist_over scenario with the cell's side walls
# (limits.payload_y), so that a payload too heavy to be lifted quickly over the full-width
# wall cannot swing out around its ends either (docs/FORMAT.md).
# The second case: a full-width wall that the payload must be hoisted over, then lowered
# behind. Same crane and force limits as three_obstacles.
name: hoist_over_walled
crane:
  gravity: 9.81
  mass_rail: 2.2
  mass_trolley: 1.155
  mass_payload: 0.5
  inertia_x: 1.0
  inertia_y: 0.6
  inertia_hoist: 0.4
  friction:
    x:
      viscous_pos: 12.0
      viscous_neg: 10.0
      dry_pos: [4.828, 18.034, -173.073, 456.755, -354.355]
      dry_neg: [4.495, 2.616, -80.966, 309.336, -309.336]
    y:
      viscous_pos: 8.0
      viscous_neg: 9.0
      dry_pos: [2.575, 7.649, -35.323, 39.248, -2.0]
      dry_neg: [2.905, -3.07, 5.883, 15.656, -26.112]
    hoist:
      viscous: 6.0
      dry: 1.0
limits:
  trolley_x: [0.0, 0.5]
  trolley_y: [0.0, 0.6]
  rope_length: [0.15, 0.70]
  force_x: [-8.0, 8.0]
  force_y: [-5.0, 5.0]
  force_hoist: [-7.5, -2.0]
  payload_y: [0.0, 0.6]        # the cell's side walls [m]
start: [0.05, 0.30, -0.60]
goal: [0.45, 0.30, -0.60]
obstacles:
  - name: wall
    x: [0.20, 0.28]
    y: [0.00, 0.60]
    z: [-0.75, -0.36]
planner:
  dt: 0.01
  snap_weight: 0.001
  safety_margin: 0.01
  rope_points: 10
