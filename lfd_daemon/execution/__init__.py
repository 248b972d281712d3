"""Reproduction of a learned task on the robot: the pure plan, and the `execute` shell."""
