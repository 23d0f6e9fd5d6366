"""Robots: per-robot settings (data next to each URDF) and their kinematic models."""

from console.robots.config import Robot, RobotSettings, available_robots, load_robot

__all__ = ["Robot", "RobotSettings", "available_robots", "load_robot"]
