"""The live path: the teleoperation loop, the safety filter and the recordings."""
