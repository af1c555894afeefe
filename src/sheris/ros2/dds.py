"""DDS plumbing with ROS 2's conventions: the domain, localhost-only discovery, names, QoS.

- Domain: ``ROS_DOMAIN_ID`` (default 0).
- Discovery: localhost only by default (ROS 2's ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``):
  the participant uses the loopback interface only, multicast off, and finds its peers by
  unicast on 127.0.0.1 (participant indices chosen automatically, so several processes on the
  host see each other). ``network=True`` uses Cyclone's defaults (every interface, multicast).
  When ``CYCLONEDDS_URI`` is set it is honoured as it is (it replaces sheris' configuration).
- Names: ROS 2 topic ``/a/b`` is the DDS topic ``rt/a/b``.
- QoS: :data:`DEFAULT` (RELIABLE, VOLATILE, KEEP_LAST 10) for streams, :data:`LATCHED`
  (TRANSIENT_LOCAL, KEEP_LAST 1) for state, :data:`SENSOR` (BEST_EFFORT, KEEP_LAST 5); all
  restricted to XCDR1, the representation ROS 2 uses.

:class:`Node` owns one participant and its writers and readers; a reader hands every sample
to a callback in Cyclone's receive thread (keep callbacks short: queue the sample).
"""

from __future__ import annotations

import os
import re
import threading

from cyclonedds._clayer import ddspy_take
from cyclonedds.core import DDSException, InstanceState, Listener, Policy, Qos, SampleState, \
    ViewState
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from . import fastcdr

#: DDS domain ids ROS 2 allows (the RTPS port formula leaves 0..232).
MAX_DOMAIN_ID = 232
#: Participants per host per domain reachable by localhost unicast discovery.
MAX_PARTICIPANTS = 32

_XCDR1 = Policy.DataRepresentation(use_cdrv0_representation=True)
_RELIABLE = Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100))
DEFAULT = Qos(_RELIABLE, Policy.Durability.Volatile, Policy.History.KeepLast(10), _XCDR1)
LATCHED = Qos(_RELIABLE, Policy.Durability.TransientLocal, Policy.History.KeepLast(1), _XCDR1)
SENSOR = Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile,
             Policy.History.KeepLast(5), _XCDR1)

_ANY = SampleState.Any | ViewState.Any | InstanceState.Any
_TOKEN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def domain_id(env=None) -> int:
    """The ROS 2 domain: ``ROS_DOMAIN_ID`` (default 0); ``ValueError`` naming it if it is not
    an integer in [0, 232]."""
    env = os.environ if env is None else env
    text = env.get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return 0
    try:
        value = int(text)
    except ValueError:
        raise ValueError(f"ROS_DOMAIN_ID: expected an integer in [0, {MAX_DOMAIN_ID}] "
                         f"(got {text!r})") from None
    if not 0 <= value <= MAX_DOMAIN_ID:
        raise ValueError(f"ROS_DOMAIN_ID: expected an integer in [0, {MAX_DOMAIN_ID}] "
                         f"(got {value!r})")
    return value


#: Cyclone's threads that carry user data: receiving, delivering to readers, timed events
#: (heartbeats, acknowledgements, retransmits).
DATA_THREADS = ("recv", "recvUC", "recvMC", "dq.user", "tev")


def threads_config(priority: int) -> str:
    """The ``<Threads>`` element putting :data:`DATA_THREADS` under SCHED_FIFO at ``priority``
    ("" for 0: Cyclone's default scheduling)."""
    if not priority:
        return ""
    return "<Threads>%s</Threads>" % "".join(
        "<Thread name=\"%s\"><Scheduling><Class>realtime</Class><Priority>%d</Priority>"
        "</Scheduling></Thread>" % (name, priority) for name in DATA_THREADS)


def fifo_allowed(priority: int) -> bool:
    """Whether this process may put a thread under SCHED_FIFO at ``priority`` (tried on a
    short-lived thread: Cyclone would fail to start its threads otherwise)."""
    ok = []

    def probe():
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            ok.append(True)
        except (AttributeError, OSError):
            pass
    th = threading.Thread(target=probe, name="sheris-fifo-probe")
    th.start()
    th.join()
    return bool(ok)


def localhost_config(domain: int, priority: int = 0) -> str:
    """Cyclone DDS configuration (XML) for discovery on this host only; ``priority`` > 0: its
    data threads under SCHED_FIFO at that priority (:func:`threads_config`)."""
    return ("<CycloneDDS><Domain id=\"%d\">%s<General>"
            "<Interfaces><NetworkInterface address=\"127.0.0.1\"/></Interfaces>"
            "<AllowMulticast>false</AllowMulticast></General>"
            "<Discovery><ParticipantIndex>auto</ParticipantIndex>"
            "<MaxAutoParticipantIndex>%d</MaxAutoParticipantIndex>"
            "<Peers><Peer address=\"127.0.0.1\"/></Peers></Discovery>"
            "</Domain></CycloneDDS>" % (domain, threads_config(priority), MAX_PARTICIPANTS - 1))


def topic_name(name: str) -> str:
    """The DDS topic of a ROS 2 topic: ``/SHER/measured_js`` -> ``rt/SHER/measured_js``.
    ``ValueError`` for a name that is not absolute or has an invalid token."""
    if not isinstance(name, str) or not name.startswith("/"):
        raise ValueError(f"topic: expected an absolute ROS 2 name starting with / (got {name!r})")
    tokens = name[1:].split("/")
    if not all(_TOKEN.match(t) for t in tokens):
        raise ValueError(f"topic: each part must be letters, digits and _ , not starting with "
                         f"a digit (got {name!r})")
    out = "rt" + name
    if len(out) > 256:
        raise ValueError(f"topic: the DDS name is limited to 256 characters (got {len(out)})")
    return out


def namespace(name: str) -> str:
    """A checked namespace: ``/SHER`` (a leading / added, the trailing one removed)."""
    if not isinstance(name, str) or not name.strip("/"):
        raise ValueError(f"namespace: expected a ROS 2 name such as /SHER (got {name!r})")
    ns = "/" + name.strip("/")
    topic_name(ns)  # validates the tokens
    return ns


#: The domains this process has created, with how many nodes use each: a domain (and its
#: configuration) must exist before a participant joins it, and exists once per process.
_DOMAINS: dict[int, list] = {}
_LOCK = threading.Lock()


def _join(domain: int, config: str | None) -> Domain:
    with _LOCK:
        entry = _DOMAINS.get(domain)
        if entry is None:
            entry = _DOMAINS[domain] = [Domain(domain, config), 0]
        entry[1] += 1
        return entry[0]


def _leave(domain: int) -> None:
    with _LOCK:
        entry = _DOMAINS[domain]
        entry[1] -= 1
        if entry[1] == 0:
            del _DOMAINS[domain]
            entry[0].__del__()


class Node:
    """A DDS participant speaking ROS 2: ``publisher(topic, type)``, ``subscribe(topic, type,
    callback)``; ``close()`` deletes everything (also on ``with``)."""

    def __init__(self, domain: int | None = None, *, network: bool = False, priority: int = 0):
        """``priority``: SCHED_FIFO priority of Cyclone's data threads (0: default
        scheduling); applies to the first node of a domain in this process (the domain's
        configuration), not with ``network`` or ``CYCLONEDDS_URI``."""
        self.domain = domain_id() if domain is None else int(domain)
        if not 0 <= self.domain <= MAX_DOMAIN_ID:
            raise ValueError(f"domain: expected an integer in [0, {MAX_DOMAIN_ID}] "
                             f"(got {domain!r})")
        self.network = bool(network)
        config = None if network or os.environ.get("CYCLONEDDS_URI") else \
            localhost_config(self.domain, priority if priority and fifo_allowed(priority) else 0)
        self._domain = _join(self.domain, config)
        self.participant = DomainParticipant(self.domain)
        self._topics: dict[str, Topic] = {}
        self._entities: list = []

    def _topic(self, name: str, cls) -> Topic:
        dds = topic_name(name)
        topic = self._topics.get(dds)
        if topic is None:
            topic = self._topics[dds] = Topic(self.participant, dds, cls)
        elif topic.data_type is not cls:
            raise ValueError(f"topic {name}: already used with type {topic.data_type.__name__}")
        return topic

    def publisher(self, name: str, cls, qos: Qos = DEFAULT) -> DataWriter:
        writer = DataWriter(self.participant, self._topic(name, cls), qos=qos)
        self._entities.append(writer)
        return writer

    def subscribe(self, name: str, cls, callback, qos: Qos = DEFAULT) -> DataReader:
        """A reader calling ``callback(sample)`` for each valid sample received (in Cyclone's
        thread), decoded by :func:`.fastcdr.decoder` (what ``reader.take`` does, faster)."""
        decode = fastcdr.decoder(cls)

        def on_data(reader):
            if reader is None:  # (called while the reader is being deleted)
                return
            ret = ddspy_take(reader._ref, _ANY, 64)
            if type(ret) is int:
                raise DDSException(ret, f"Occurred while taking data in {reader!r}")
            for data, info in ret:
                if info.valid_data:  # (else a writer that went away)
                    sample = decode(data)
                    sample.sample_info = info
                    callback(sample)

        reader = DataReader(self.participant, self._topic(name, cls), qos=qos,
                            listener=Listener(on_data_available=on_data))
        self._entities.append(reader)
        return reader

    def polled(self, name: str, cls, callback, qos: Qos = DEFAULT):
        """A reader without a listener: the returned ``poll()`` takes what has arrived and
        calls ``callback(sample)`` for each valid sample in the caller's thread (a control
        loop's, once per cycle: nothing to hand over, no receive thread to wait for; an empty
        poll costs under a microsecond); it returns how many."""
        reader = self.reader(name, cls, qos)
        ref, decode = reader._ref, fastcdr.decoder(cls)

        def poll() -> int:
            ret = ddspy_take(ref, _ANY, 64)
            if type(ret) is int:
                raise DDSException(ret, f"Occurred while taking data in {reader!r}")
            n = 0
            for data, info in ret:
                if info.valid_data:
                    sample = decode(data)
                    sample.sample_info = info
                    callback(sample)
                    n += 1
            return n
        return poll

    def reader(self, name: str, cls, qos: Qos = DEFAULT) -> DataReader:
        """A reader without a callback (poll it with ``take``)."""
        reader = DataReader(self.participant, self._topic(name, cls), qos=qos)
        self._entities.append(reader)
        return reader

    def close(self) -> None:
        """Delete the participant and everything in it, then the domain (idempotent).
        Cyclone's Python binding deletes entities in ``__del__``; it is called here so that
        the deletion happens now, not whenever the objects are collected."""
        entities, self._entities = getattr(self, "_entities", []), []
        # A listener callback in progress holds a reference to its reader: were ours dropped
        # first, the callback's would be the last one, and the reader's deletion would run in
        # its own listener, waiting for itself (a deadlock seen under load). Removing the
        # listener waits for a callback in progress; then the entities go, here and now.
        for e in entities:
            if isinstance(e, DataReader) and e._listener is not None:
                e.set_listener(None)
        for e in entities:
            e.__del__()
        entities.clear()
        self._topics.clear()
        participant, self.participant = getattr(self, "participant", None), None
        if participant is not None:
            participant.__del__()
            _leave(self.domain)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
