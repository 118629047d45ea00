"""The viser scene: draws the robot state, the world and the path; plans nothing."""
