"""``McapLog``: an MCAP file in ROS 2's conventions, written with Foxglove's SDK.

The file has the ``ros2`` profile, one ``ros2msg`` schema per ROS 2 type (:mod:`.schemas`), one
``cdr`` channel per topic (with rosbag2's ``offered_qos_profiles``), and messages whose log
time is the run's time in ns (the simulated time). Chunks are lz4-compressed.

The container is written by ``foxglove-sdk`` (Foxglove's MCAP writer, in Rust): the ``mcap``
package's pure-Python writer manages about 6e4 messages/s on the shared 2-core host, short
of the 1e5 a 1 kHz log of a dozen topics needs to be written faster than real time
(benchmarks/logs.py measures both). Each log has its own SDK context, so its channels reach
only its file.
"""

from __future__ import annotations

import json
from pathlib import Path

from .schemas import definition

#: Version of sheris' MCAP log layout (the ``sheris`` metadata record's ``format``).
FORMAT = "sheris.mcap/1"
#: Name of the metadata record sheris writes.
METADATA = "sheris"
#: ROS 2 QoS of every channel, as rosbag2 records it (RELIABLE, VOLATILE, KEEP_LAST 10);
#: rosbags reads it, ros2 bag play offers it again.
_QOS = ("- history: 1\n  depth: 10\n  reliability: 1\n  durability: 2\n"
        "  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n"
        "  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n"
        "  liveliness: 1\n  liveliness_lease_duration:\n    sec: 2147483647\n"
        "    nsec: 4294967295\n  avoid_ros_namespace_conventions: false")
_LATCHED_QOS = _QOS.replace("depth: 10", "depth: 1").replace("durability: 2", "durability: 1")


class McapLog:
    """An MCAP log being written (mutable): ``channel(topic, type)``, ``write(...)``,
    ``close()`` (also on ``with``). ``ValueError`` naming ``option`` and the path when the
    file cannot be created."""

    def __init__(self, path: str | Path, *, option: str = "path"):
        import foxglove
        from foxglove.mcap import MCAPCompression, MCAPWriteOptions

        self.path = Path(path)
        try:  # the SDK's own error says little: check the path the way the CLI does
            with open(self.path, "wb"):
                pass
        except OSError as exc:
            raise ValueError(f"{option}: cannot write: {exc.strerror or exc} "
                             f"(got {str(path)!r})") from None
        self._context = foxglove.Context()
        self._writer = foxglove.open_mcap(
            self.path, allow_overwrite=True, context=self._context,
            writer_options=MCAPWriteOptions(profile="ros2", compression=MCAPCompression.Lz4,
                                            compression_threads=0))
        self._channels: dict[str, tuple[object, str]] = {}
        self._schemas: dict[str, object] = {}
        self.messages = 0
        self.closed = False

    def channel(self, topic: str, ros_type: str, *, latched: bool = False):
        """The channel of ``topic`` (created at its first use) carrying ``ros_type``
        (``sensor_msgs/msg/JointState``); ``ValueError`` if the topic has another type."""
        from foxglove import Channel, Schema

        known = self._channels.get(topic)
        if known is not None:
            if known[1] != ros_type:
                raise ValueError(f"topic {topic}: already logged with type {known[1]} "
                                 f"(got {ros_type})")
            return known[0]
        schema = self._schemas.get(ros_type)
        if schema is None:
            schema = self._schemas[ros_type] = Schema(
                name=ros_type, encoding="ros2msg", data=definition(ros_type).encode("utf-8"))
        channel = Channel(topic, message_encoding="cdr", schema=schema, context=self._context,
                          metadata={"offered_qos_profiles": _LATCHED_QOS if latched else _QOS})
        self._channels[topic] = (channel, ros_type)
        return channel

    def write(self, channel, log_time: int, data: bytes) -> None:
        """One message: CDR ``data`` (bytes) on ``channel`` at ``log_time`` (ns)."""
        channel.base.log(data, log_time, None)  # Channel.log minus its checks for JSON/str
        self.messages += 1

    def metadata(self, values: dict) -> None:
        """The ``sheris`` metadata record: ``format`` and each value as JSON text."""
        record = {"format": FORMAT}
        record.update({key: json.dumps(value) for key, value in values.items()})
        self._writer.write_metadata(METADATA, record)

    def close(self) -> Path:
        """Write the summary and close the file (idempotent); returns its path."""
        if not self.closed:
            self.closed = True
            for channel, _ in self._channels.values():
                channel.close()
            self._writer.close()
        return self.path

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
