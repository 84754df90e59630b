"""Paths shared by every test (ROS-free: tests/sysid imports this without rclpy)."""
from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
SHARED = REPO.parent / 'shared'
