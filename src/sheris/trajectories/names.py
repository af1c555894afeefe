"""The standard trajectories' names, in the order ``sheris evaluate`` runs them (no imports:
reading run files sorts by them without loading the trajectory code and scipy)."""

STANDARD = ("circle", "spiral", "point_to_point", "anterior_three_directions", "cannulation")
