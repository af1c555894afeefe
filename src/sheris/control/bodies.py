"""Where the tool's parts sit in the chain of link frames (:meth:`Robot.link_frames`).

The controller keeps the shaft, the snake and the tip clear of the eye's keep-outs; the shaft
runs from the tool frame S0 to the snake base S, and the snake's axis points are the frames from
S to the tip. The point velocities the constraints need are computed in the C++ core
(``cpp/src/control_points.cpp``) from the same chain.
"""

#: Index of the tool frame S0 and of the snake base S in ``Robot.link_frames``.
TOOL_FRAME = 5
SNAKE_BASE_FRAME = 6
