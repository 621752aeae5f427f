"""The ROS 2 types of a recording: rosbags' store of ROS 2 Humble's messages with Foxglove's
image annotations and pegbot's own types registered."""

from __future__ import annotations

from functools import cache

from pegbot.recording.topics import FOXGLOVE_MSGS, JOINT_COMMAND_MSG, SIGHTING_MSG


@cache
def typestore():
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    for name, text in FOXGLOVE_MSGS.items():
        types.update(get_types_from_msg(text, name))
    types.update(get_types_from_msg(SIGHTING_MSG, "pegbot_msgs/msg/Sighting"))
    types.update(get_types_from_msg(JOINT_COMMAND_MSG, "pegbot_msgs/msg/JointCommand"))
    store.register(types)
    return store
