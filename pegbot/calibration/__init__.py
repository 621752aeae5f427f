"""Calibrating a robot once: the arm and camera mount from ChArUco views on any station
(`procedure.py`). Units: m, rad, px."""
