"""Paths shared by every test (ROS-free: tests/sysid imports this without rclpy)."""
from __future__ import annotations

import os
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
#: The shared/ folder of samples from outside the project (rosbag2-samples, labview-samples,
#: real-data): $ESTIMATION_NODES_SHARED when set (a colcon workspace, where the repo is
#: ws/src/estimation_nodes and shared/ lies elsewhere), else ../shared beside the repo.
SHARED = Path(os.environ.get('ESTIMATION_NODES_SHARED') or REPO.parent / 'shared')

#: Hypothesis examples per reader in the fuzz suite (tests/sysid/fuzz): 200 in `make test`,
#: 2000 in `make fuzz` (which sets SYSID_FUZZ_EXAMPLES).
FUZZ_EXAMPLES = int(os.environ.get('SYSID_FUZZ_EXAMPLES', '200'))
