# Settings of the UR5e for hybrid-planner. Kinematics and collision cylinders live in ur5e.urdf;
# this file holds what a URDF cannot say. Adding an arm = a new folder with these two files.
name: ur5e
urdf: ur5e.urdf
base_link: base_link
flange_link: flange
tool_link: tcp
# Distance [m] of the tool centre point from the flange along the flange z axis
# (Robotiq 2F-85-sized gripper; the URDF's tcp joint carries the same default).
tool_offset_m: 0.17
# Reach [m]: the largest distance of the flange centre from the shoulder joint's centre (joint 2's
# origin, on the base axis). From the URDF's DH chain: the arm stretched out (|a2| + |a3|), the wrist
# bent sideways, max over q5 of sqrt((|a2| + |a3| + sqrt(d5^2 + (d6 sin q5)^2))^2 + (d4 + d6 cos q5)^2)
# = 0.9689 m (a random search over configurations finds the same), rounded up. Universal Robots'
# data sheet quotes a reach of 850 mm, which is not a bound on the flange centre. The tool centre point
# is within reach_m + tool_offset_m of the shoulder (1.1154 m at most with this tool), and the A* grid
# is by default the box around the base axis this gives, from the mounting plane up
# (RobotModel.workspace, planner.workspace_grid).
reach_m: 0.97
# Mounting plane (table) height [m] in the base frame: no link may reach below it.
mounting_plane_z_m: 0.0
# Links that may not be checked against the mounting plane (they stand on it by construction).
plane_check_skip: [base_link, shoulder_link]
# Link pairs that touch by construction (neighbours across a joint, or packed wrist bodies):
# self-collision is checked for every other pair of links.
self_collision_skip:
  - [base_link, shoulder_link]
  - [base_link, upper_arm_link]
  - [shoulder_link, upper_arm_link]
  - [upper_arm_link, forearm_link]
  - [forearm_link, wrist_1_link]
  - [wrist_1_link, wrist_2_link]
  - [wrist_1_link, wrist_3_link]
  - [wrist_2_link, wrist_3_link]
  - [wrist_2_link, gripper]
  - [wrist_3_link, gripper]
# Singularity pruning of the configuration database: a configuration is dropped when
# |det J| of the 6x6 geometric Jacobian at the flange is below this value [m^3].
# For UR arms det J = a2 a3 sin(q3) sin(q5) (a2 cos q2 + a3 cos(q2+q3) + d5 sin(q2+q3+q4)),
# so the threshold bounds the elbow (q3), wrist (q5) and shoulder (wrist over the base axis) terms together.
singularity_det_min_m3: 0.001
# The start/rest pose [deg]: elbow up, tool pointing down, facing +x (the tool above the
# table in front of the base). Service and planner start here unless told otherwise.
home_q_deg: [180, -90, 90, -90, -90, 0]
# Joint speed limit used by the online controller [rad/s] (UR5e max is 3.14; collaborative default lower).
max_joint_speed_rad_s: 1.0
# Speed and separation monitoring, ISO/TS 15066:2016 clause 5.5.4 (planner/safety/separation.py):
# S_p = v_h (T_r + T_s) + v_r T_r + min(v_r T_s / 2, max stopping distance) + C + Z_d + Z_r,
# floored at min_distance_m. Conservative round values for a planning study: CHECK THEM against
# this arm's own user manual (stopping time and distance appendix, for its payload, speed and
# extension) and the cell's risk assessment before anyone stands next to a running arm.
safety:
  # T_r [s]: sensing (motion capture at >= 100 Hz plus processing, ~10-20 ms) + one planning
  # tick + control latency (RTDE at 500 Hz) + brake initiation (the CB3 manual: braking starts
  # within 24 ms of a category 1/2 stop); rounded up.
  reaction_time_s: 0.1
  # T_s [s]: worst-case stopping time of joints 0-2. The e-Series user manual gives it as graphs
  # per joint for category 0/1/2 stops (33/66/100 % speed, extension, payload); the CB3 UR5's
  # published category 0 worst case is 0.53 s (shoulder, 5 kg, full extension, 183 deg/s), and its
  # manual has the safety system supervise category 1/2 stops to reach 0 rad/s within 0.5 s. Rounded up.
  stopping_time_s: 0.6
  # Upper bound [m] of the stopping distance S_s: the CB3 UR5's worst case is 0.70 rad at the
  # shoulder, i.e. 0.70 rad x ~1.0 m (0.85 m reach + 0.17 m tool) = 0.7 m. If the arm's
  # "Stopping Distance Limit" safety function is configured, use that limit plus its 40 mm accuracy.
  max_stopping_distance_m: 0.75
  # C [m]: ISO 13855 intrusion distance. 0: the person is tracked as whole-body shape models and
  # the separation is measured to their surfaces, so no body part reaches in undetected.
  intrusion_m: 0.0
  # Z_d [m]: position uncertainty of the tracked person (a marker-based motion-capture system
  # is accurate to a few mm; 0.02 m also covers the marker-to-body-model fit).
  sensor_uncertainty_m: 0.02
  # Z_r [m]: position uncertainty of the robot: repeatability is 0.03 mm (UR5e data sheet); the
  # margin covers URDF calibration error and link deflection under payload.
  robot_uncertainty_m: 0.01
  # v_h [m/s] assumed when a person's velocity is not measured: ISO 13855 walking speed.
  default_human_speed_mps: 1.6
  # Floor [m] of S_p: the fixed safety distance the planner uses (HybridOptions.safety_distance,
  # the scenarios' safety_distance; the paper's section IV gives no number).
  min_distance_m: 0.02
