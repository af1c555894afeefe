"""Teleoperation relative to the eye: Phantom Omni mapping (scaling, clutch, tremor filter,
watchdog), force feedback (filtered, dead band from the estimate's std, rate limited), device
streams (recorded, scripted, adversarial) and the keyboard teleop. Units: m, rad, s, N. Start
with :class:`TeleopMapping` or :class:`TeleopSession`."""

from .device import DeviceSample, StreamPlayer, read_stream, scripted_stream, write_stream
from .filters import OneEuroFilter
from .fuzz import adversarial_stream
from .haptics import HapticFeedback, tip_force_in_eye
from .keyboard import KeyboardDevice
from .mapping import ForceFeedback, TeleopConfig, TeleopMapping, force_feedback
from .session import TeleopSession, start_configuration

__all__ = ["DeviceSample", "ForceFeedback", "HapticFeedback", "KeyboardDevice",
           "OneEuroFilter", "StreamPlayer", "TeleopConfig", "TeleopMapping", "TeleopSession",
           "adversarial_stream", "force_feedback", "read_stream", "scripted_stream",
           "start_configuration", "tip_force_in_eye", "write_stream"]
