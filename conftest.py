"""
Fixtures shared by the unit tests of every package (the system tests add theirs in tests/).

Parallel runs (``make test``: pytest-xdist, ``-n JOBS``): each worker process gets its own
share of the ROS domain ids (``DRIVEBY_DOMAIN_SHARD``, see
:func:`driveby_bringup.local_graph.domain_shard`) and its own ``ROS_DOMAIN_ID`` from that
share, set before any test starts a DDS participant, so tests in different workers never
see each other's topics. The whole-system tests that stream over DDS (the ``graph`` fixture,
or marked ``dds`` in ``tests/``) share one xdist group, so they run one after another in one
worker beside the other tests, never two process graphs at once on the 2 cores. A run that
collects no test fails (pytest's exit code 5 is kept).
"""
import os
from pathlib import Path

import pytest


def _worker_index():
    """Return (index, count) of this xdist worker, or None outside a parallel run."""
    name = os.environ.get('PYTEST_XDIST_WORKER', '')
    count = os.environ.get('PYTEST_XDIST_WORKER_COUNT', '')
    if not name.startswith('gw') or not count:
        return None
    return int(name[2:]), int(count)


def pytest_configure(config):
    """Give this xdist worker its own share of DDS domains and its own ROS_DOMAIN_ID."""
    worker = _worker_index()
    if worker is None:
        return
    from driveby_bringup.local_graph import DOMAIN_SHARD_ENV, free_domain_id
    index, count = worker
    os.environ[DOMAIN_SHARD_ENV] = f'{index}/{count}'
    os.environ['ROS_DOMAIN_ID'] = str(free_domain_id())


@pytest.hookimpl(tryfirst=True)       # before xdist reads the groups
def pytest_collection_modifyitems(config, items):
    """Run the process-graph tests one after another in one worker (xdist group ``graph``)."""
    system = Path(__file__).resolve().parent / 'tests'
    for item in items:
        in_graph = 'graph' in getattr(item, 'fixturenames', ())
        system_dds = item.get_closest_marker('dds') is not None and system in item.path.parents
        if in_graph or system_dds:
            item.add_marker(pytest.mark.xdist_group('graph'))


@pytest.fixture
def ros_context():
    """Yield a fresh rclpy Context on this run's ROS domain, shut down afterwards."""
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(os.environ.get('ROS_DOMAIN_ID', '0')))
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)
