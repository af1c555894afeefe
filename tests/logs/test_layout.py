"""docs/foxglove-layout.json: valid JSON, every panel of the layout tree configured, and every
topic and message path it plots exists in a sheris log (resolved against the messages rosbags
deserialises from one), so the layout does not show empty panels."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from sheris.logs import TOPICS

pytest.importorskip("rosbags")
from rosbags.highlevel import AnyReader  # noqa: E402

LAYOUT = Path(__file__).resolve().parents[2] / "docs" / "foxglove-layout.json"
LOGGED = {name if name.startswith("/") else f"/SHER/{name}" for name in TOPICS}


def _panels(node):
    if isinstance(node, str):
        yield node
    else:
        yield from _panels(node["first"])
        yield from _panels(node["second"])


def _references(config):
    """(topic, field path or None) of everything the panels show."""
    for panel, c in config["configById"].items():
        for p in c.get("paths", []):
            topic, _, path = p["value"].partition(".")
            yield topic, path
        if "topicPath" in c:
            yield c["topicPath"], None
        yield from ((topic, None) for topic in c.get("topics", {}))
        yield from ((layer["topic"], None) for layer in c.get("layers", {}).values()
                    if "topic" in layer)


def _resolve(msg, path: str):
    for part in re.findall(r"[A-Za-z_]\w*|\[\d+\]", path):
        msg = msg[int(part[1:-1])] if part.startswith("[") else getattr(msg, part)
    return msg


def test_the_layout_configures_every_panel():
    config = json.loads(LAYOUT.read_text(encoding="utf-8"))
    assert set(_panels(config["layout"])) == set(config["configById"])
    kinds = {panel.split("!")[0] for panel in config["configById"]}
    assert {"3D", "Plot"} <= kinds


def test_every_topic_and_path_of_the_layout_is_in_a_log(log_file):
    config = json.loads(LAYOUT.read_text(encoding="utf-8"))
    refs = list(_references(config))
    assert {t for t, _ in refs} <= LOGGED
    first = {}
    with AnyReader([log_file]) as reader:
        for c, _, raw in reader.messages():
            if c.topic not in first:
                first[c.topic] = reader.deserialize(raw, c.msgtype)
    for topic, path in refs:
        if topic == "/SHER/reference_cp":  # an evaluated run's only (tests/logs/test_report)
            continue
        if topic == "/SHER/status":  # written when the controller's status changes
            continue
        assert topic in first, topic
        if path:
            assert isinstance(_resolve(first[topic], path), float), (topic, path)
    assert config["configById"]["3D!sheris"]["followTf"] == "eye"
