"""The message types a robot node reads and writes that are not in every ROS installation
(ROS4HRI's ``hri_msgs`` and ``hri_actions_msgs``, HARK's ``hark_msgs``), as their ``.msg``
text, and the ROS 1 classes generated from it at run time with genpy (no catkin workspace).

The definitions are those of the packages' releases (comments left out: a message's MD5 sum,
which ROS 1 checks between publisher and subscriber, is computed from the fields and
constants only, so these classes talk to nodes built from the real packages).
``hri_actions_msgs/Intent`` is the ROS 1 (noetic) release's, whose first field is ``intent``;
later releases renamed it ``action``.
"""

from __future__ import annotations

from functools import cache
from typing import Any

__all__ = ["DEFINITIONS", "ENGAGEMENT", "ros1_classes", "ros1_message_text"]

DEFINITIONS: dict[str, str] = {
    "hri_msgs/IdsList": "std_msgs/Header header\nstring[] ids\n",
    "hri_msgs/EngagementLevel": (
        "std_msgs/Header header\n"
        "uint8 UNKNOWN=0\nuint8 DISENGAGED=1\nuint8 ENGAGING=2\nuint8 ENGAGED=3\nuint8 DISENGAGING=4\n"
        "uint8 level\n"),
    "hri_actions_msgs/Intent": (
        "string intent\n"
        "string ENGAGE_WITH = __intent_engage_with__\nstring MOVE_TO = __intent_move_to__\n"
        "string GUIDE = __intent_guide__\nstring GRAB_OBJECT = __intent_grab_object__\n"
        "string BRING_OBJECT = __intent_bring_object__\nstring PLACE_OBJECT = __intent_place_object__\n"
        "string GREET = __intent_greet__\nstring SAY = __intent_say__\n"
        "string PRESENT_CONTENT = __intent_present_content__\n"
        "string PERFORM_MOTION = __intent_perform_motion__\n"
        "string START_ACTIVITY = __intent_start_activity__\nstring STOP_ACTIVITY = __intent_stop_activity__\n"
        "string WAKEUP = __intent_wakeup__\nstring SUSPEND = __intent_suspend__\n"
        "string data\n"
        "string source\n"
        "string ROBOT_ITSELF = __myself__\nstring REMOTE_SUPERVISOR = __remote_supervisor__\n"
        "string UNKNOWN_AGENT = __unknown_agent__\nstring UNKNOWN = __unknown__\n"
        "string modality\n"
        "string MODALITY_SPEECH = __modality_speech__\nstring MODALITY_MOTION = __modality_motion__\n"
        "string MODALITY_TOUCHSCREEN = __modality_touchscreen__\nstring MODALITY_OTHER = __modality_other__\n"
        "string MODALITY_INTERNAL = __modality_internal__\n"
        "uint8 priority\n"
        "float32 confidence\n"),
    "hark_msgs/HarkSourceVal": "int32 id\nfloat32 power\nfloat32 x\nfloat32 y\nfloat32 z\n"
                               "float32 azimuth\nfloat32 elevation\n",
    "hark_msgs/HarkSource": "std_msgs/Header header\nint32 count\nint32 exist_src_num\n"
                            "hark_msgs/HarkSourceVal[] src\n",
}

# hri_msgs/EngagementLevel's levels
ENGAGEMENT = {"UNKNOWN": 0, "DISENGAGED": 1, "ENGAGING": 2, "ENGAGED": 3, "DISENGAGING": 4}

_DEPENDS = {"hri_msgs/IdsList": ["std_msgs/Header"], "hri_msgs/EngagementLevel": ["std_msgs/Header"],
            "hri_actions_msgs/Intent": [], "hark_msgs/HarkSourceVal": [],
            "hark_msgs/HarkSource": ["std_msgs/Header", "hark_msgs/HarkSourceVal"]}


def ros1_message_text(name: str, header_text: str) -> str:
    """``name``'s definition with its dependencies, as ``gendeps --cat`` (and a ROS 1 bag's
    connection header) writes it: each after a line of 80 '=' and ``MSG: type``."""
    parts = [DEFINITIONS[name]]
    for dep in _DEPENDS[name]:
        text = header_text if dep == "std_msgs/Header" else DEFINITIONS[dep]
        parts.append(f"MSG: {dep}\n{text}")
    return ("\n" + "=" * 80 + "\n").join(parts)


@cache
def ros1_classes() -> dict[str, Any]:
    """The ROS 1 message classes of :data:`DEFINITIONS` (rospy's genpy must be importable);
    generated once per process (genpy writes and imports a module for each)."""
    from genpy.dynamic import generate_dynamic
    from std_msgs.msg import Header
    out: dict[str, Any] = {}
    for name in DEFINITIONS:
        out[name] = generate_dynamic(name, ros1_message_text(name, Header._full_text))[name]
    return out
