"""The station backends behind `pegbot.robot_io.station.Station`: simulated, hardware."""
