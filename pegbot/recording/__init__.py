"""Recordings of runs: one MCAP file per run with ROS 2 message types (what the camera saw,
what the detector found, what the servos were told and echoed, the run log and the serial
lines, on the station's clock), read back for export, replay and viewing."""

from pegbot.recording.reader import Recording
from pegbot.recording.tap import RecordingStation
from pegbot.recording.writer import McapRecorder

__all__ = ["McapRecorder", "Recording", "RecordingStation"]
