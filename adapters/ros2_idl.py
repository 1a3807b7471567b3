# mypy: disable-error-code="type-arg,assignment,valid-type"
"""The ROS 2 message types the node reads and writes, as DDS types for cyclonedds: the
names ROS 2 gives them on the wire (``<pkg>::msg::dds_::<Name>_``) and their fields in
order, so that their CDR bytes are a ROS 2 node's (checked against the rosbags library's
serializer, ``tests/test_ros2.py``).

This module imports cyclonedds (import it only where ROS 2 is used). It does not use
``from __future__ import annotations``: cyclonedds reads the field types from the class
annotations and resolves nested types by their names in this module.
"""

from dataclasses import dataclass, field

from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float32, float64, int32, sequence, uint8, uint32

__all__ = ["TYPES", "dds_name"]


def dds_name(ros_type: str) -> str:
    """``hri_msgs/IdsList`` -> ``hri_msgs::msg::dds_::IdsList_``."""
    pkg, name = ros_type.split("/")
    return f"{pkg}::msg::dds_::{name}_"


@dataclass
class Time(IdlStruct, typename=dds_name("builtin_interfaces/Time")):
    sec: int32 = 0
    nanosec: uint32 = 0

@dataclass
class Header(IdlStruct, typename=dds_name("std_msgs/Header")):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""

@dataclass
class String(IdlStruct, typename=dds_name("std_msgs/String")):
    data: str = ""

@dataclass
class Bool(IdlStruct, typename=dds_name("std_msgs/Bool")):
    data: bool = False

@dataclass
class Vector3(IdlStruct, typename=dds_name("geometry_msgs/Vector3")):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0

@dataclass
class Quaternion(IdlStruct, typename=dds_name("geometry_msgs/Quaternion")):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0

@dataclass
class Transform(IdlStruct, typename=dds_name("geometry_msgs/Transform")):
    translation: Vector3 = field(default_factory=Vector3)
    rotation: Quaternion = field(default_factory=Quaternion)

@dataclass
class TransformStamped(IdlStruct, typename=dds_name("geometry_msgs/TransformStamped")):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    transform: Transform = field(default_factory=Transform)

@dataclass
class TFMessage(IdlStruct, typename=dds_name("tf2_msgs/TFMessage")):
    transforms: sequence[TransformStamped] = field(default_factory=list)

@dataclass
class IdsList(IdlStruct, typename=dds_name("hri_msgs/IdsList")):
    header: Header = field(default_factory=Header)
    ids: sequence[str] = field(default_factory=list)

@dataclass
class EngagementLevel(IdlStruct, typename=dds_name("hri_msgs/EngagementLevel")):
    header: Header = field(default_factory=Header)
    level: uint8 = 0

@dataclass
class Intent(IdlStruct, typename=dds_name("hri_actions_msgs/Intent")):
    intent: str = ""
    data: str = ""
    source: str = ""
    modality: str = ""
    priority: uint8 = 128
    confidence: float32 = 1.0

@dataclass
class HarkSourceVal(IdlStruct, typename=dds_name("hark_msgs/HarkSourceVal")):
    id: int32 = 0
    power: float32 = 0.0
    x: float32 = 0.0
    y: float32 = 0.0
    z: float32 = 0.0
    azimuth: float32 = 0.0
    elevation: float32 = 0.0

@dataclass
class HarkSource(IdlStruct, typename=dds_name("hark_msgs/HarkSource")):
    header: Header = field(default_factory=Header)
    count: int32 = 0
    exist_src_num: int32 = 0
    src: sequence[HarkSourceVal] = field(default_factory=list)

TYPES: dict[str, type] = {
    "builtin_interfaces/Time": Time,
    "std_msgs/Header": Header,
    "std_msgs/String": String,
    "std_msgs/Bool": Bool,
    "geometry_msgs/Vector3": Vector3,
    "geometry_msgs/Quaternion": Quaternion,
    "geometry_msgs/Transform": Transform,
    "geometry_msgs/TransformStamped": TransformStamped,
    "tf2_msgs/TFMessage": TFMessage,
    "hri_msgs/IdsList": IdsList,
    "hri_msgs/EngagementLevel": EngagementLevel,
    "hri_actions_msgs/Intent": Intent,
    "hark_msgs/HarkSourceVal": HarkSourceVal,
    "hark_msgs/HarkSource": HarkSource,
}
