name: hover-near-path
description: |
  A person's hand hovers beside the wrist's path and barely moves (paper section VII: "frequent
  re-planning even when the human barely moves"); the arm carries its gripper pointing down
  from (0.42, -0.10, 0.30) m to (0.42, 0.40, 0.30) m.
  What it models: the hand (a 6 cm sphere) is held still at (0.50, 0.175, 0.55) m, where the
  wrist of the gripper-down configuration passes about 2 cm from it, with a slow postural sway
  of 6 mm over 2 s and, on top, tremor plus motion-capture noise: a new offset of up to
  1.5 mm per axis every 50 ms. The positions barely change, but the velocities the planner is
  given (the slopes of that signal, up to ~6 cm/s per axis) change direction every few frames,
  as a finite-difference estimate from a real feed does. Until 2026-12 this scenario let the
  hand drift 3.6 cm back and forth once a second instead.
robot: ur5e
start_q: [2.7586, -1.7826, 1.8556, -1.7435, -1.83, 0.0]
goal: [0.42, 0.40, 0.30]
safety_distance: 0.02
dt: 0.02
max_duration_s: 20
obstacles:
  - id: hand
    kind: sphere
    role: person
    radius: 0.06
    jitter: {amplitude_m: 0.0015, period_s: 0.05, seed: 8}
    keyframes:
      - {t: 0.0, position: [0.50, 0.175, 0.55]}
      - {t: 2.0, position: [0.50, 0.181, 0.546]}
      - {t: 4.0, position: [0.50, 0.175, 0.55]}
      - {t: 6.0, position: [0.50, 0.181, 0.546]}
      - {t: 8.0, position: [0.50, 0.175, 0.55]}
expect:
  min_reconfigurations: 0
