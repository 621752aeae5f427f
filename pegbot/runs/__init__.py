"""Runs: the mission end to end on a station (the simulator, the firmware in the loop, the
robot) and the replay of a recorded run; what the commands call."""
