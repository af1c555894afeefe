"""Baselines the kinematics benchmark runs side by side with sheris' C++ IK."""
