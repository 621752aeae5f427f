"""The hardware station on pegbot-fw under simavr: servo frames at the frame rate."""

import numpy as np

from pegbot.robot_io.hardware.drivers import Uno
from pegbot.robot_io.hardware.serial_link import SerialLink

FUZZ_LINES = 10_000
FULL_OFF = 4096  # the event log's count for an output held low (no pulse)
# millis() advances in 1.024 ms ticks and skips one now and then: the watchdog's resolution
MILLIS_QUANTUM_US = 2048


def test_hardware_station_sends_servo_frames_at_the_frame_rate(emu, params):
    from pegbot.robot_io.hardware.station import HardwareStation
    from pegbot.robot_io.station import Station

    link = SerialLink(emu.pty, timeout_s=0.2)
    uno = Uno(link, params)
    uno.handshake()
    station = HardwareStation(uno, params, camera=None)
    assert isinstance(station, Station)
    q = params.home_q.copy()
    q[3] += 0.2
    station.command_servos(q)
    n0 = len(emu.events("SERVO"))
    station.wait(0.5)
    frames = (len(emu.events("SERVO")) - n0) / 4
    assert 0.5 * params.pca9685.frame_hz * 0.8 <= frames <= 0.5 * params.pca9685.frame_hz * 1.1
    one_count = np.abs(station.board.codec.decode(station.board.last_frame.counts + 1) - station.servo_echo())
    assert np.all(np.abs(station.servo_echo() - q) <= 0.5 * one_count + 1e-12)
    link.close()
