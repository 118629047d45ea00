name: walk-past
description: |
  A person walks past the work cell along the front edge of the bench, close beside the arm,
  at 1.2 m/s, just as the arm starts its move from (0.42, -0.10, 0.30) m to (0.42, 0.40, 0.30) m
  with its gripper pointing down.
  What it models: the person's body is a vertical capsule (radius 0.17 m, 1.04 m tall, from
  just below the table top to head height) walking in -y along the line x = 0.645 m, z = 0.45 m
  from y = 0.25 m at t = 0 to y = -3 m. The body passes 9 mm outside the wrist and gripper
  of the arm's start configuration (the arm reaches to x = 0.465 m there) and at least 2.5 mm
  outside every configuration of the arm's nominal path (capsule model): near the arm, never
  into it, wherever the arm stops along that path. The person is closest to the arm at
  t = 0.25 s and walks away from it (and from the arm's path, which runs in +y) from then on.
robot: ur5e
start_q: [2.7586, -1.7826, 1.8556, -1.7435, -1.83, 0.0]
goal: [0.42, 0.40, 0.30]
safety_distance: 0.02
dt: 0.02
max_duration_s: 20
obstacles:
  - id: person
    kind: capsule
    role: person
    radius: 0.17
    length: 0.7
    keyframes:
      - {t: 0.0, position: [0.645, 0.25, 0.45]}
      - {t: 2.7083, position: [0.645, -3.0, 0.45]}
expect:
  min_reconfigurations: 0
