"""Tests of the force sensing area (a package, so module names cannot clash with other areas)."""
