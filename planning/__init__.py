"""Kinematics, dynamics, trajectories and verification for the pegbot arm."""
