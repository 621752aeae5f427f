"""The simulated robot: the Drake world, the camera with its render engine and D435i
effects, the servo and track models, and the station they make."""
