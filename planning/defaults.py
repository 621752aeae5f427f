"""The insertion's default geometry (m), in a module light enough for the command line."""

STANDOFF_M = 0.04  # pre-insert distance from the hole's mouth
DEPTH_M = 0.025  # insertion depth
