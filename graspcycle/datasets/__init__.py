"""LeRobot v3.0 datasets of grasp attempts and calibration points: schema, writer, reader, tools."""
