"""The real robot's path: the line protocol, the serial link, the Uno driver, the hardware
station, the plan player, and the firmware (`firmware/`) with its build."""
