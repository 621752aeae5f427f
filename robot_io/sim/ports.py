"""The simulated station's diagram ports: names, types and units.

Inputs:
    servo_counts    (4,) PCA9685 counts in joint order (whole numbers); held between updates.
    base_velocity   (1,) car speed along its path, m/s (positive ahead).
Outputs:
    color_image         Drake ImageRgba8U, the camera's colour frame.
    depth_image         Drake ImageDepth32F, m; 0 where there is no return.
    servo_command_echo  (4,) rad: the angles the servos were last told (after clamping and
                        PCA9685 quantisation), as the real station reports them.
    true_state          (simulation only) [x_car, q1..q4, v_car, qd1..qd4], m, rad, m/s, rad/s.
"""

SERVO_COUNTS = "servo_counts"
BASE_VELOCITY = "base_velocity"
COLOR_IMAGE = "color_image"
DEPTH_IMAGE = "depth_image"
SERVO_COMMAND_ECHO = "servo_command_echo"
TRUE_STATE = "true_state"
