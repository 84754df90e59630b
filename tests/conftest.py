"""
Shared test fixtures; ROS-free, so that tests/sysid runs where rclpy is not installed.

DDS stays on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) and every test that uses
DDS gets a ROS_DOMAIN_ID of its own from ``ros_domain``, so tests and parallel runs do not
hear each other. Node tests (tests/estimation_nodes, marked ``ros``) run the installed
executables in <prefix>/lib/estimation_nodes, exactly what ``ros2 run estimation_nodes
NAME`` starts; ``make test`` installs them first.

Markers: ``ros`` (needs rclpy and DDS; every test under tests/estimation_nodes gets it) and
``slow`` (takes more than a few seconds). ``make test-unit`` runs ``-m "not ros and not
slow"``. Figures a test measures go to the ``figures`` fixture, which writes them into the
test report (a "figures" section per test and a summary at the end of the run).
"""
from __future__ import annotations

import contextlib
import fcntl
import itertools
import os
from pathlib import Path
import random
import sys
import tempfile
from typing import Iterator

from hypothesis import settings
import pytest

from support import SHARED

# Property and fuzz tests draw the same examples on every run of make test (a run that
# drew a new failing case would fail a landing that changed nothing there); make fuzz
# explores: SYSID_FUZZ_PROFILE=explore draws new ones each time (and 2000 per reader).
settings.register_profile('fixed', derandomize=True)
settings.register_profile('explore', derandomize=False)
settings.load_profile(os.environ.get('SYSID_FUZZ_PROFILE', 'fixed'))

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
os.environ.setdefault('MPLBACKEND', 'Agg')
# Discovery announcements every 0.5 s instead of 3 s (tests/fastdds_discovery.xml says why).
os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE',
                      str(Path(__file__).with_name('fastdds_discovery.xml')))

# Domain ids 1..100 (valid for every RMW, and below the ports of Linux's ephemeral range).
# Each test takes the next one, starting from ROS_DOMAIN_ID when it is set (make test sets
# one per run) and from a random id otherwise, and holds a lock file on it while it runs:
# test runs at the same time on one machine skip the ids another run holds.
_START = int(os.environ['ROS_DOMAIN_ID']) - 1 \
    if os.environ.get('ROS_DOMAIN_ID', '').isdigit() \
    else random.Random(os.getpid()).randrange(100)
_DOMAINS = itertools.cycle((_START + i) % 100 + 1 for i in range(100))
_FIGURES: list[tuple[str, str]] = []
FIGURES_SECTION = 'Captured figures call'  # what pytest names the section of add_report_section
_LOCKS = Path(tempfile.gettempdir()) / 'estimation_nodes-test-domains'


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark every test under tests/estimation_nodes as ``ros``."""
    node_tests = Path(__file__).resolve().parent / 'estimation_nodes'
    for item in items:  # by place in tests/, not by name: the clone may be called so too
        if Path(str(item.fspath)).resolve().is_relative_to(node_tests):
            item.add_marker(pytest.mark.ros)


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    """Keep the figures section of each test's report for the summary (xdist workers too)."""
    if report.when == 'teardown':  # the fixture adds the section as it is torn down
        _FIGURES.extend((report.nodeid, text) for name, text in report.sections
                        if name == FIGURES_SECTION)


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    """Print the figures that tests measured, once, at the end of the run."""
    if _FIGURES:
        terminalreporter.section('figures measured by the tests')
        for nodeid, text in _FIGURES:
            terminalreporter.write_line(f'{nodeid}:')
            for line in text.splitlines():
                terminalreporter.write_line(f'    {line}')


@pytest.fixture
def figures(request: pytest.FixtureRequest) -> Iterator[list[str]]:
    """Lines a test appends here go into its report section 'figures' and the run summary."""
    lines: list[str] = []
    yield lines
    if lines:
        text = '\n'.join(lines)
        request.node.add_report_section('call', 'figures', text)


def _claim_domain(stack: contextlib.ExitStack) -> int:
    """Take the next domain id no other test run on this machine holds; hold it in stack."""
    _LOCKS.mkdir(parents=True, exist_ok=True)
    for _ in range(100):
        domain = next(_DOMAINS)
        lock = open(_LOCKS / f'{domain}.lock', 'w')  # noqa: SIM115 - held until the test ends
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        stack.callback(lock.close)
        return domain
    raise RuntimeError(f'every ROS domain id 1..100 is held by another test run ({_LOCKS})')


@pytest.fixture
def ros_domain(monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    """Return a fresh ROS_DOMAIN_ID and set it in this process's environment."""
    with contextlib.ExitStack() as stack:
        domain = _claim_domain(stack)
        monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
        monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        yield domain


@pytest.fixture
def extra_ros_domain(ros_domain: int) -> Iterator[int]:
    """A second domain id for a test that runs two separate graphs one after the other."""
    with contextlib.ExitStack() as stack:
        yield _claim_domain(stack)


@pytest.fixture
def shared_bags() -> Path:
    """The two rosbag2-recorded sample bags of ../shared/rosbag2-samples/."""
    path = SHARED / 'rosbag2-samples'
    if not path.is_dir():
        pytest.skip(f'{path} is not there (it comes with the shared/ folder beside the repo; '
                    'ESTIMATION_NODES_SHARED=DIR names another)')
    return path
