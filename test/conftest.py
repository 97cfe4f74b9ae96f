"""Session-wide test environment.

Runs at import time, before any test module (or another conftest) can import rclpy:

* ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` always: no DDS traffic leaves this machine.
* ``ROS_DOMAIN_ID``: one random domain in 1..100 per pytest session, so concurrent runs on the
  same machine do not see each other's nodes; ``CIRCHYD_TEST_DOMAIN_ID`` overrides it.
* ``AMENT_PREFIX_PATH`` includes ``sys.prefix`` (the venv holding the ROS wheels and the
  installed circhyd_ros share/ files).
* The repository root is ``sys.path[0]``, so tests import the working tree's ``circhyd_ros``.

Subprocesses started by tests inherit these variables through ``os.environ``.
"""
import os
import random
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent


def _domain_id():
    override = os.environ.get('CIRCHYD_TEST_DOMAIN_ID', '').strip()
    if override:
        try:
            value = int(override)
        except ValueError:
            raise RuntimeError(
                f'CIRCHYD_TEST_DOMAIN_ID must be an integer, got {override!r}') from None
        if not 0 <= value <= 232:
            raise RuntimeError(f'CIRCHYD_TEST_DOMAIN_ID must be in 0..232, got {value}')
        return value
    return random.SystemRandom().randint(1, 100)


os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['ROS_DOMAIN_ID'] = str(_domain_id())
# Worker/child pytest processes (e.g. pytest-xdist) inherit this and reuse the same domain.
os.environ['CIRCHYD_TEST_DOMAIN_ID'] = os.environ['ROS_DOMAIN_ID']

_prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
if not any(os.path.realpath(p) == os.path.realpath(sys.prefix) for p in _prefixes):
    _prefixes.insert(0, sys.prefix)
os.environ['AMENT_PREFIX_PATH'] = os.pathsep.join(_prefixes)

if sys.path[:1] != [str(REPO_ROOT)]:
    sys.path.insert(0, str(REPO_ROOT))

import pytest  # noqa: E402  (after the environment is set)


#: An MCAP file written by rosbag2 itself (see test/fixtures/README.md).
ROSBAG2_FILE = REPO_ROOT / 'test' / 'fixtures' / 'only_topics.mcap'


@pytest.fixture
def rosbag2_bag() -> Path:
    """The rosbag2-written MCAP of test/fixtures/ (fails, never skips, when it is missing)."""
    if not ROSBAG2_FILE.is_file():
        pytest.fail(f'{ROSBAG2_FILE} is missing (see test/fixtures/README.md)')
    return ROSBAG2_FILE


def pytest_report_header(config):
    return (f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}")
