"""The firmware in the loop: pegbot-fw under simavr (the emulated board, its faults) and
the simulated robot, advanced together on the simulation's clock."""
