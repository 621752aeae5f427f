"""The ROS 2 types of a recording: rosbags' store of ROS 2 Humble's messages with
pegbot_msgs/msg/JointCommand registered."""

from __future__ import annotations

from functools import cache

from pegbot.recording.topics import JOINT_COMMAND_MSG


@cache
def typestore():
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg(JOINT_COMMAND_MSG, "pegbot_msgs/msg/JointCommand"))
    return store
