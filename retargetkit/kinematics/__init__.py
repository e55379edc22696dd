"""Kinematics: skeletons, motions, rotations and forward kinematics of joint trees."""
