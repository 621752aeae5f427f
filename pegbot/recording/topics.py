"""The recording's topics and their ROS 2 types, and the frame names of its /tf tree."""

from __future__ import annotations

COLOR = "/camera/color/image_raw"  # sensor_msgs/msg/Image, bgr8
DEPTH = "/camera/aligned_depth_to_color/image_raw"  # sensor_msgs/msg/Image, 16UC1 (the Z16 unit)
CAMERA_INFO = "/camera/color/camera_info"
JOINT_STATES = "/joint_states"  # the echoed joints (rad)
JOINT_COMMANDS = "/joint_commands"  # pegbot_msgs/msg/JointCommand: angles (rad) and PCA9685 counts
TF = "/tf"
ROBOT_DESCRIPTION = "/robot_description"  # the URDF, latched
DETECTIONS = "/pegbot/detections"  # JSON per sighted frame
EVENTS = "/pegbot/events"  # the run log's records, JSON
SERIAL = "/pegbot/serial"  # the serial log's lines, JSON
PARAMS = "/pegbot/params"  # the model in force (intrinsics, camera mount, DH table), JSON, latched

TYPES = {
    COLOR: "sensor_msgs/msg/Image",
    DEPTH: "sensor_msgs/msg/Image",
    CAMERA_INFO: "sensor_msgs/msg/CameraInfo",
    JOINT_STATES: "sensor_msgs/msg/JointState",
    JOINT_COMMANDS: "pegbot_msgs/msg/JointCommand",
    TF: "tf2_msgs/msg/TFMessage",
    ROBOT_DESCRIPTION: "std_msgs/msg/String",
    DETECTIONS: "std_msgs/msg/String",
    EVENTS: "std_msgs/msg/String",
    SERIAL: "std_msgs/msg/String",
    PARAMS: "std_msgs/msg/String",
}
LATCHED = (ROBOT_DESCRIPTION, PARAMS)

ODOM = "odom"
CAMERA_OPTICAL = "camera_color_optical_frame"

# the one message type of pegbot's own (its definition travels in the file's schema)
JOINT_COMMAND_MSG = """std_msgs/Header header
string[] name
float64[] position
uint16[] counts
"""
