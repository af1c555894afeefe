"""sheris on the wire: the robot as a ROS 2 node (CRTK topics, the Gazebo velocity interface),
teleoperation from ROS 2 devices and the hardware boundary, spoken with Cyclone DDS directly
(no ROS 2 install needed). Units SI. See docs/ros2.md.
"""
