"""The packaged parts' kinds: the tracked robot's (`tracked4r`). Each is data: what it
supplies is named by reference, imported only when a station is built with it."""

from pegbot.robot_io.parts import BoardKind, PartKind, register_board, register_part

register_board(
    BoardKind(
        "uno-pegbot-fw",
        "an Arduino Uno running pegbot-fw over USB serial (PCA9685 on I2C, L298N on PWM pins)",
        driver="pegbot.robot_io.hardware.drivers:open_uno",
        emulator="pegbot.robot_io.firmware_loop.loop:emulated_uno",
    )
)
register_part(
    PartKind(
        "mg996r-pca9685",
        "actuators",
        "MG996R hobby servos on a PCA9685 (pulse width per channel, no feedback)",
        tables=("servo", "servos", "pca9685"),
        simulated="pegbot.robot_io.sim.parts:add_hobby_servos",
        board="uno-pegbot-fw",
        calibration=("servo", "arm"),
        units="PCA9685 counts",
    )
)
register_part(
    PartKind(
        "tracks-l298n",
        "base",
        "two tracks on an L298N: a speed along the car's path (m/s)",
        tables=("car", "motors", "base_control"),
        simulated="pegbot.robot_io.sim.parts:add_tracks",
        board="uno-pegbot-fw",
    )
)
register_part(
    PartKind(
        "d435i",
        "camera",
        "Intel RealSense D435i on the last link: colour and aligned depth",
        tables=("camera",),
        simulated="pegbot.robot_io.sim.parts:add_d435i",
        driver="pegbot.cameras:open_realsense",
        calibration=("camera", "arm"),
    )
)

# LeKiwi's (`lekiwi`): their figures, schema and simulated models; their drivers come with
# issue 44's hardware path (`pegbot robots` lists what each supplies)
register_part(
    PartKind(
        "sts3215-bus",
        "actuators",
        "Feetech STS3215 bus servos in position mode (12-bit encoders, their own P loop) on a "
        "half-duplex serial bus",
        tables=("servo", "servos", "bus"),
        simulated="pegbot.robot_io.sim.parts:add_bus_servos",
        units="STS3215 steps",
    )
)
register_part(
    PartKind(
        "kiwi-omni",
        "base",
        "three omniwheels 120 degrees apart on STS3215 servos in velocity mode: a holonomic base",
        tables=("car", "omni", "base_control"),
        simulated="pegbot.robot_io.sim.parts:add_omni_base",
    )
)
register_part(
    PartKind(
        "uvc-rgb",
        "camera",
        "a UVC colour camera (640x480 at 30 fps, MJPEG, no depth) on the gripper",
        tables=("camera",),
        simulated="pegbot.robot_io.sim.parts:add_uvc_camera",
    )
)
