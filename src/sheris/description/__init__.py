"""Robot descriptions generated from the parameter file: URDF and the mimic-joint coupling."""

from .coupling import (VirtualJoint, coupling_matrix, full_joint_names, pinocchio_joint_order,
                       virtual_joint_values, virtual_joints)
from .urdf import to_urdf, write_urdf

__all__ = ["VirtualJoint", "coupling_matrix", "full_joint_names", "pinocchio_joint_order",
           "to_urdf", "virtual_joint_values", "virtual_joints", "write_urdf"]
