"""rclpy nodes of the EHA graph: plant, fault_injector, estimator, controller (see docs/interfaces.md)."""
