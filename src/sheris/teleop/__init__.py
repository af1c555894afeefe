"""Teleoperation relative to the eye: Phantom Omni mapping (scaling, clutch, tremor filter,
watchdog, force feedback), device streams (recorded, scripted) and the keyboard teleop.
Units: m, rad, s, N. Start with :class:`TeleopMapping` or :class:`TeleopSession`."""

from .device import DeviceSample, StreamPlayer, read_stream, scripted_stream, write_stream
from .filters import OneEuroFilter
from .keyboard import KeyboardDevice
from .mapping import ForceFeedback, TeleopConfig, TeleopMapping, force_feedback
from .session import TeleopSession, start_configuration

__all__ = ["DeviceSample", "ForceFeedback", "KeyboardDevice", "OneEuroFilter", "StreamPlayer",
           "TeleopConfig", "TeleopMapping", "TeleopSession", "force_feedback", "read_stream",
           "scripted_stream", "start_configuration", "write_stream"]
