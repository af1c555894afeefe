"""ROS 2 message definitions as rosbag2 stores them in an MCAP file (``ros2msg`` encoding).

A schema is the type's ``.msg`` text (field types fully qualified: ``std_msgs/Header``)
followed by the text of every type it depends on, depth first, each after a line of 80 ``=``
and ``MSG: pkg/Type``: what rosbag2's MCAP storage writes and what Foxglove, rosbags and
mcap-ros2-support parse. The definitions are the ROS 2 (Humble) common_interfaces' and CRTK's
fields, comments left out.
"""

from __future__ import annotations

#: ROS 2 type -> its fields as ``.msg`` text, in the order of the ROS 2 ``.msg`` file.
MSG = {
    "builtin_interfaces/msg/Time": "int32 sec\nuint32 nanosec",
    "std_msgs/msg/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "std_msgs/msg/String": "string data",
    "std_msgs/msg/MultiArrayDimension": "string label\nuint32 size\nuint32 stride",
    "std_msgs/msg/MultiArrayLayout": "std_msgs/MultiArrayDimension[] dim\nuint32 data_offset",
    "std_msgs/msg/Float64MultiArray": "std_msgs/MultiArrayLayout layout\nfloat64[] data",
    "sensor_msgs/msg/JointState": "std_msgs/Header header\nstring[] name\nfloat64[] position\n"
                                  "float64[] velocity\nfloat64[] effort",
    "geometry_msgs/msg/Point": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/msg/Vector3": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/msg/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w",
    "geometry_msgs/msg/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation",
    "geometry_msgs/msg/PoseStamped": "std_msgs/Header header\ngeometry_msgs/Pose pose",
    "geometry_msgs/msg/Vector3Stamped": "std_msgs/Header header\ngeometry_msgs/Vector3 vector",
    "geometry_msgs/msg/Twist": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular",
    "geometry_msgs/msg/TwistStamped": "std_msgs/Header header\ngeometry_msgs/Twist twist",
    "geometry_msgs/msg/Wrench": "geometry_msgs/Vector3 force\ngeometry_msgs/Vector3 torque",
    "geometry_msgs/msg/WrenchStamped": "std_msgs/Header header\ngeometry_msgs/Wrench wrench",
    "geometry_msgs/msg/Transform": "geometry_msgs/Vector3 translation\n"
                                   "geometry_msgs/Quaternion rotation",
    "geometry_msgs/msg/TransformStamped": "std_msgs/Header header\nstring child_frame_id\n"
                                          "geometry_msgs/Transform transform",
    "tf2_msgs/msg/TFMessage": "geometry_msgs/TransformStamped[] transforms",
    "crtk_msgs/msg/OperatingState": "std_msgs/Header header\nstring state\nbool is_homed\n"
                                    "bool is_busy",
}

_RULE = "=" * 80


def _short(ros_type: str) -> str:
    """``std_msgs/msg/Header`` -> ``std_msgs/Header`` (how a .msg file names a type)."""
    pkg, _, name = ros_type.split("/")
    return f"{pkg}/{name}"


def _full(field_type: str) -> str | None:
    """The ROS 2 type of a field's type (``std_msgs/Header[]`` -> ``std_msgs/msg/Header``);
    None for a primitive."""
    base = field_type.split("[")[0]
    if "/" not in base:
        return None
    pkg, name = base.split("/")
    return f"{pkg}/msg/{name}"


def _dependencies(ros_type: str, seen: dict) -> None:
    for line in MSG[ros_type].splitlines():
        dep = _full(line.split()[0])
        if dep is not None and dep not in seen:
            seen[dep] = None
            _dependencies(dep, seen)


def definition(ros_type: str) -> str:
    """The ``ros2msg`` schema text of ``ros_type`` (``sensor_msgs/msg/JointState``) with its
    dependencies; ``ValueError`` for a type sheris does not log."""
    if ros_type not in MSG:
        raise ValueError(f"type: expected one of {', '.join(MSG)} (got {ros_type!r})")
    seen: dict = {}
    _dependencies(ros_type, seen)
    parts = [MSG[ros_type] + "\n"]
    parts += [f"{_RULE}\nMSG: {_short(dep)}\n{MSG[dep]}\n" for dep in seen]
    return "".join(parts)
