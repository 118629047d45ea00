"""The live side of the service: the world model, the feed ingest, replays, the control loop, the driver, the robot state and tasks."""
