"""The acting half: primitive executor, inverse kinematics goals, ruckig trajectories, safety."""
