"""The ROS 2 messages sheris speaks, as Cyclone DDS types with ROS 2's wire conventions.

ROS 2 type ``pkg/msg/T`` is the DDS type ``pkg::msg::dds_::T_`` (Python typename
``pkg.msg.dds_.T_``); every struct is final (XCDR1, what ROS 2's Cyclone RMW uses) with the
fields in the order of the ROS 2 ``.msg`` file. Units follow the ROS conventions (SI: m, rad,
m/s, N; time as integer seconds and nanoseconds).

The classes are named as in ROS 2 without the suffix (``JointState`` is
``sensor_msgs/msg/JointState``); :data:`ROS_TYPES` maps every ROS 2 name to its class.
"""

# No ``from __future__ import annotations``: cyclonedds reads the evaluated field types.

from dataclasses import dataclass, field

from cyclonedds.idl import IdlStruct
from cyclonedds.idl import annotations as annotate
from cyclonedds.idl import types

int32, uint32, uint8 = types.int32, types.uint32, types.uint8
float32, float64 = types.float32, types.float64
seq = types.sequence


# ---- builtin_interfaces, std_msgs ----------------------------------------------------------------
@dataclass
@annotate.final
class Time(IdlStruct, typename="builtin_interfaces.msg.dds_.Time_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
@annotate.final
class Header(IdlStruct, typename="std_msgs.msg.dds_.Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
@annotate.final
class String(IdlStruct, typename="std_msgs.msg.dds_.String_"):
    data: str = ""


@dataclass
@annotate.final
class Empty(IdlStruct, typename="std_msgs.msg.dds_.Empty_"):
    # IDL has no empty struct: ROS 2's generator adds this one-byte placeholder.
    structure_needs_at_least_one_member: uint8 = 0


@dataclass
@annotate.final
class MultiArrayDimension(IdlStruct, typename="std_msgs.msg.dds_.MultiArrayDimension_"):
    label: str = ""
    size: uint32 = 0
    stride: uint32 = 0


@dataclass
@annotate.final
class MultiArrayLayout(IdlStruct, typename="std_msgs.msg.dds_.MultiArrayLayout_"):
    dim: seq[MultiArrayDimension] = field(default_factory=list)
    data_offset: uint32 = 0


@dataclass
@annotate.final
class Float64MultiArray(IdlStruct, typename="std_msgs.msg.dds_.Float64MultiArray_"):
    layout: MultiArrayLayout = field(default_factory=MultiArrayLayout)
    data: seq[float64] = field(default_factory=list)


# ---- sensor_msgs -------------------------------------------------------------------------------
@dataclass
@annotate.final
class JointState(IdlStruct, typename="sensor_msgs.msg.dds_.JointState_"):
    header: Header = field(default_factory=Header)
    name: seq[str] = field(default_factory=list)
    position: seq[float64] = field(default_factory=list)
    velocity: seq[float64] = field(default_factory=list)
    effort: seq[float64] = field(default_factory=list)


@dataclass
@annotate.final
class Joy(IdlStruct, typename="sensor_msgs.msg.dds_.Joy_"):
    header: Header = field(default_factory=Header)
    axes: seq[float32] = field(default_factory=list)
    buttons: seq[int32] = field(default_factory=list)


# ---- geometry_msgs -----------------------------------------------------------------------------
@dataclass
@annotate.final
class Point(IdlStruct, typename="geometry_msgs.msg.dds_.Point_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
@annotate.final
class Quaternion(IdlStruct, typename="geometry_msgs.msg.dds_.Quaternion_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
@annotate.final
class Pose(IdlStruct, typename="geometry_msgs.msg.dds_.Pose_"):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
@annotate.final
class PoseStamped(IdlStruct, typename="geometry_msgs.msg.dds_.PoseStamped_"):
    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)


@dataclass
@annotate.final
class Vector3(IdlStruct, typename="geometry_msgs.msg.dds_.Vector3_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
@annotate.final
class Twist(IdlStruct, typename="geometry_msgs.msg.dds_.Twist_"):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
@annotate.final
class TwistStamped(IdlStruct, typename="geometry_msgs.msg.dds_.TwistStamped_"):
    header: Header = field(default_factory=Header)
    twist: Twist = field(default_factory=Twist)


@dataclass
@annotate.final
class Wrench(IdlStruct, typename="geometry_msgs.msg.dds_.Wrench_"):
    force: Vector3 = field(default_factory=Vector3)
    torque: Vector3 = field(default_factory=Vector3)


@dataclass
@annotate.final
class WrenchStamped(IdlStruct, typename="geometry_msgs.msg.dds_.WrenchStamped_"):
    header: Header = field(default_factory=Header)
    wrench: Wrench = field(default_factory=Wrench)


# ---- crtk_msgs ---------------------------------------------------------------------------------
@dataclass
@annotate.final
class OperatingState(IdlStruct, typename="crtk_msgs.msg.dds_.OperatingState_"):
    header: Header = field(default_factory=Header)
    state: str = ""
    is_homed: bool = False
    is_busy: bool = False


@dataclass
@annotate.final
class StringStamped(IdlStruct, typename="crtk_msgs.msg.dds_.StringStamped_"):
    header: Header = field(default_factory=Header)
    string: str = ""


# ---- omni_msgs ---------------------------------------------------------------------------------
@dataclass
@annotate.final
class OmniButtonEvent(IdlStruct, typename="omni_msgs.msg.dds_.OmniButtonEvent_"):
    grey_button: int32 = 0
    white_button: int32 = 0


@dataclass
@annotate.final
class OmniFeedback(IdlStruct, typename="omni_msgs.msg.dds_.OmniFeedback_"):
    force: Vector3 = field(default_factory=Vector3)  # N
    position: Vector3 = field(default_factory=Vector3)  # m


@dataclass
@annotate.final
class OmniState(IdlStruct, typename="omni_msgs.msg.dds_.OmniState_"):
    header: Header = field(default_factory=Header)
    locked: bool = False
    close_gripper: bool = False
    pose: Pose = field(default_factory=Pose)  # m
    current: Vector3 = field(default_factory=Vector3)  # A
    velocity: Vector3 = field(default_factory=Vector3)  # m/s


def ros_name(cls) -> str:
    """The ROS 2 name of a message class: ``sensor_msgs/msg/JointState``."""
    pkg, msg, _, name = cls.__idl_typename__.split("::") if "::" in cls.__idl_typename__ \
        else cls.__idl_typename__.split(".")
    return f"{pkg}/{msg}/{name[:-1]}"


ALL = (Time, Header, String, Empty, MultiArrayDimension, MultiArrayLayout, Float64MultiArray,
       JointState, Joy, Point, Quaternion, Pose, PoseStamped, Vector3, Twist, TwistStamped,
       Wrench, WrenchStamped, OperatingState, StringStamped, OmniButtonEvent, OmniFeedback,
       OmniState)

#: ROS 2 name -> message class.
ROS_TYPES = {ros_name(c): c for c in ALL}


def dds_name(cls) -> str:
    """The DDS type name on the wire: ``sensor_msgs::msg::dds_::JointState_``."""
    return cls.__idl_typename__.replace(".", "::")


def stamp(t: float) -> Time:
    """A ROS time of ``t`` seconds (t >= 0)."""
    sec = int(t)
    nanosec = min(int(round((t - sec) * 1e9)), 999_999_999)
    return Time(sec, nanosec)


def seconds(time: Time) -> float:
    """A ROS time in seconds."""
    return time.sec + time.nanosec * 1e-9
