"""Pure numerical core of pistontribo_ros (numpy/scipy/numba only; never imports rclpy)."""
