"""
Shared test fixtures.

DDS stays on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) and every test that uses
DDS gets a ROS_DOMAIN_ID of its own from ``ros_domain``, so tests and parallel runs do not
hear each other. Node tests run the installed executables in <prefix>/lib/estimation_nodes,
exactly what ``ros2 run estimation_nodes NAME`` starts; ``make test`` installs them first.
"""
from __future__ import annotations

import itertools
import os
from pathlib import Path
import random
import sys

import pytest

from support import SHARED

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
os.environ.setdefault('MPLBACKEND', 'Agg')

# Domain ids 1..100 (valid for every RMW, and below the ports of Linux's ephemeral range).
# Each test takes the next one, starting from ROS_DOMAIN_ID when it is set (make test sets
# one per run) and from a random id otherwise, so runs at the same time rarely share one.
_START = int(os.environ['ROS_DOMAIN_ID']) - 1 \
    if os.environ.get('ROS_DOMAIN_ID', '').isdigit() \
    else random.Random(os.getpid()).randrange(100)
_DOMAINS = itertools.cycle((_START + i) % 100 + 1 for i in range(100))


@pytest.fixture
def ros_domain(monkeypatch: pytest.MonkeyPatch) -> int:
    """Return a fresh ROS_DOMAIN_ID and set it in this process's environment."""
    domain = next(_DOMAINS)
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return domain


@pytest.fixture
def extra_ros_domain(ros_domain: int) -> int:
    """A second domain id for a test that runs two separate graphs one after the other."""
    return next(_DOMAINS)


@pytest.fixture
def shared_bags() -> Path:
    """The two rosbag2-recorded sample bags of ../shared/rosbag2-samples/."""
    path = SHARED / 'rosbag2-samples'
    if not path.is_dir():
        pytest.skip(f'{path} is not there (it comes with the shared/ folder beside the repo)')
    return path


def pytest_configure(config: pytest.Config) -> None:
    """Register the markers of the layout's rules (slow tests, tests that need ROS)."""
    config.addinivalue_line('markers', 'slow: takes more than a few seconds')
    config.addinivalue_line('markers', 'ros: starts real nodes over DDS')
