"""The robot's IO: the station interface (`station.py`) and its backends: `hardware/` (the
real robot), `sim/` (the simulated one) and `firmware_loop/` (pegbot-fw under simavr on the
simulated robot)."""
