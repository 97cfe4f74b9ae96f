"""Thin rclpy wrappers of the core: the plant_sim, angle_filter and controller nodes, their
parameters, and the in-process graph used by ``run_experiment --engine ros``."""
