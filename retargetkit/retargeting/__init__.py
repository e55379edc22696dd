"""Retargeting machinery every retargeter shares: scaled-human targets, IK, velocity limits."""
