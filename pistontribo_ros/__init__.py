"""pistontribo_ros: piston skirt + ring-pack tribodynamics co-simulation for ROS 2 Jazzy."""

__version__ = "0.1.0"
