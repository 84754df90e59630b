"""Fixtures of the node tests (need rclpy)."""
from __future__ import annotations

from pathlib import Path
from typing import Iterator

import pytest

from node_support import Graph


@pytest.fixture
def graph(ros_domain: int, tmp_path: Path) -> Iterator[Graph]:
    """Node processes plus an in-process test node on this test's domain, closed after it."""
    g = Graph(ros_domain, tmp_path)
    try:
        yield g
    finally:
        g.close()
