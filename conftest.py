"""Fixtures shared by the unit tests of every package (the system tests add theirs in tests/)."""
import os

import pytest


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
