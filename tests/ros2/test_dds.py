"""DDS plumbing: the domain from ROS_DOMAIN_ID, localhost-only discovery, names, QoS; and a
sample across two processes on loopback."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time
import xml.etree.ElementTree as ET

import pytest

from sheris.ros2 import dds
from sheris.ros2 import messages as m

from .client import random_domain


def test_domain_from_the_environment():
    assert dds.domain_id({}) == 0
    assert dds.domain_id({"ROS_DOMAIN_ID": " 42 "}) == 42
    for bad in ("x", "233", "-1", "1.5"):
        with pytest.raises(ValueError, match="ROS_DOMAIN_ID"):
            dds.domain_id({"ROS_DOMAIN_ID": bad})


def test_localhost_configuration_uses_loopback_only():
    root = ET.fromstring(dds.localhost_config(17))
    domain = root.find("Domain")
    assert domain.get("id") == "17"
    interfaces = domain.findall("General/Interfaces/NetworkInterface")
    assert [i.get("address") for i in interfaces] == ["127.0.0.1"]
    assert domain.findtext("General/AllowMulticast") == "false"
    assert [p.get("address") for p in domain.findall("Discovery/Peers/Peer")] == ["127.0.0.1"]
    assert domain.findtext("Discovery/ParticipantIndex") == "auto"


def test_topic_names():
    assert dds.topic_name("/SHER/measured_js") == "rt/SHER/measured_js"
    assert dds.namespace("SHER/") == "/SHER"
    for bad in ("SHER/x", "/SHER/1x", "/a//b", "/a b", "/" + "a" * 300):
        with pytest.raises(ValueError, match="topic"):
            dds.topic_name(bad)


def test_qos_profiles():
    from cyclonedds.core import Policy

    assert Policy.Reliability.Reliable(dds.DEFAULT[Policy.Reliability].max_blocking_time) in \
        dds.DEFAULT
    assert Policy.Durability.Volatile in dds.DEFAULT
    assert Policy.History.KeepLast(10) in dds.DEFAULT
    assert Policy.Durability.TransientLocal in dds.LATCHED
    assert Policy.History.KeepLast(1) in dds.LATCHED


PUBLISHER = textwrap.dedent("""
    import sys, time
    from sheris.ros2 import dds, messages as m
    node = dds.Node(int(sys.argv[1]))
    w = node.publisher("/t/latched", m.String, dds.LATCHED)
    w.write(m.String("hello from the other process"))
    print("written", flush=True)
    time.sleep(float(sys.argv[2]))
    node.close()
""")


def test_a_latched_sample_reaches_another_process_on_loopback():
    domain = random_domain()
    flags = ["-S"] if sys.flags.no_site else []
    proc = subprocess.Popen([sys.executable, *flags, "-c", PUBLISHER, str(domain), "20"],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "written"
        node = dds.Node(domain)
        got = []
        node.subscribe("/t/latched", m.String, got.append, dds.LATCHED)  # joins after the write
        t_end = time.monotonic() + 15
        while not got and time.monotonic() < t_end:
            time.sleep(0.02)
        node.close()
        assert got == [m.String("hello from the other process")]
    finally:
        proc.kill()
        proc.wait()
