"""The robot's IO: serial protocol, servo and motor drivers, firmware, and the stations."""
