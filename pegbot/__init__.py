"""pegbot: model-based peg-in-hole for a tracked car with a 4-joint servo arm."""

__version__ = "0.1.0"
