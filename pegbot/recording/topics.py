"""The recording's topics and their ROS 2 types, and the frame names of its tf tree (REP 105:
`odom` -> `base_link`, the mobile base -> the arm's links -> `camera_color_optical_frame`)."""

from __future__ import annotations

COLOR = "/camera/color/image_raw"  # sensor_msgs/msg/Image, bgr8
DEPTH = "/camera/aligned_depth_to_color/image_raw"  # sensor_msgs/msg/Image, 16UC1 (the Z16 unit)
CAMERA_INFO = "/camera/color/camera_info"
ANNOTATIONS = "/camera/color/image_annotations"  # the rings found, drawn on the colour image
JOINT_STATES = "/joint_states"  # the echoed joints (rad)
JOINT_COMMANDS = "/joint_commands"  # the commanded joints (rad), sensor_msgs/msg/JointState
JOINT_COMMAND_COUNTS = "/joint_commands/counts"  # the same commands in the actuators' counts
TF = "/tf"
TF_STATIC = "/tf_static"  # the fixed transforms, once, latched
CLOCK = "/clock"  # the station's time (s from the run's start: the simulation's in simulation)
ROBOT_DESCRIPTION = "/robot_description"  # the URDF of the base and the arm, latched
ROSOUT = "/rosout"  # the run log, one line a record, for a log view
DETECTIONS = "/pegbot/detections"  # JSON per sighted frame (what replay redoes)
SIGHTINGS = "/pegbot/sightings"  # each sighting's figures as numbers, to plot
EVENTS = "/pegbot/events"  # the run log's records, JSON
SERIAL = "/pegbot/serial"  # the serial log's lines, JSON
PARAMS = "/pegbot/params"  # the model in force (intrinsics, camera mount, DH table), JSON, latched

TYPES = {
    COLOR: "sensor_msgs/msg/Image",
    DEPTH: "sensor_msgs/msg/Image",
    CAMERA_INFO: "sensor_msgs/msg/CameraInfo",
    ANNOTATIONS: "foxglove_msgs/msg/ImageAnnotations",
    JOINT_STATES: "sensor_msgs/msg/JointState",
    JOINT_COMMANDS: "sensor_msgs/msg/JointState",
    JOINT_COMMAND_COUNTS: "std_msgs/msg/UInt16MultiArray",
    TF: "tf2_msgs/msg/TFMessage",
    TF_STATIC: "tf2_msgs/msg/TFMessage",
    CLOCK: "rosgraph_msgs/msg/Clock",
    ROBOT_DESCRIPTION: "std_msgs/msg/String",
    ROSOUT: "rcl_interfaces/msg/Log",
    DETECTIONS: "std_msgs/msg/String",
    SIGHTINGS: "pegbot_msgs/msg/Sighting",
    EVENTS: "std_msgs/msg/String",
    SERIAL: "std_msgs/msg/String",
    PARAMS: "std_msgs/msg/String",
}
LATCHED = (ROBOT_DESCRIPTION, PARAMS, TF_STATIC)

ODOM = "odom"
BASE_LINK = "base_link"  # REP 105: the mobile base (the car), on the floor under the arm
CAMERA_OPTICAL = "camera_color_optical_frame"

# pegbot's own message types (their definitions travel in the file's schemas)
SIGHTING_MSG = """std_msgs/Header header
string phase
bool found
float64 confidence
float64 target_u_px
float64 target_v_px
float64[] radii_px
geometry_msgs/Point hole_b
geometry_msgs/Point hole_c
float64 offset_m
"""
JOINT_COMMAND_MSG = """std_msgs/Header header
string[] name
float64[] position
uint16[] counts
"""  # /joint_commands before pegbot 0.2 (read back, no longer written)

# Foxglove's ROS 2 schemas for drawing on an image (foxglove_msgs)
FOXGLOVE_MSGS = {
    "foxglove_msgs/msg/Point2": "float64 x\nfloat64 y\n",
    "foxglove_msgs/msg/Color": "float64 r\nfloat64 g\nfloat64 b\nfloat64 a\n",
    "foxglove_msgs/msg/CircleAnnotation": (
        "builtin_interfaces/Time timestamp\nfoxglove_msgs/Point2 position\nfloat64 diameter\n"
        "float64 thickness\nfoxglove_msgs/Color fill_color\nfoxglove_msgs/Color outline_color\n"
    ),
    "foxglove_msgs/msg/PointsAnnotation": (
        "uint8 UNKNOWN=0\nuint8 POINTS=1\nuint8 LINE_LOOP=2\nuint8 LINE_STRIP=3\nuint8 LINE_LIST=4\n"
        "builtin_interfaces/Time timestamp\nuint8 type\nfoxglove_msgs/Point2[] points\n"
        "foxglove_msgs/Color outline_color\nfoxglove_msgs/Color[] outline_colors\n"
        "foxglove_msgs/Color fill_color\nfloat64 thickness\n"
    ),
    "foxglove_msgs/msg/TextAnnotation": (
        "builtin_interfaces/Time timestamp\nfoxglove_msgs/Point2 position\nstring text\n"
        "float64 font_size\nfoxglove_msgs/Color text_color\nfoxglove_msgs/Color background_color\n"
    ),
    "foxglove_msgs/msg/ImageAnnotations": (
        "foxglove_msgs/CircleAnnotation[] circles\nfoxglove_msgs/PointsAnnotation[] points\n"
        "foxglove_msgs/TextAnnotation[] texts\n"
    ),
}
