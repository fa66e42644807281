"""Versioned stores and the LeRobot dataset format (built on the envs' names)."""
