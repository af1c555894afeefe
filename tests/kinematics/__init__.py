"""Tests of the kinematics area (a package, so test module names cannot clash with other areas)."""
