"""
Fixtures for the whole-system tests: local process graphs and an rclpy probe node.

``graph`` starts the installed executables as separate processes on a private ROS domain
(:class:`driveby_bringup.local_graph.LocalGraph`) and always stops them and removes their Fast DDS
shared-memory files, also when the test fails (then the tail of every process's output is
printed). ``ros_probe`` is an rclpy node in a fresh ``rclpy.Context`` on the same domain,
with ``spin_until`` deadlines.
"""
import time

import pytest


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """Remember each phase's report on the item (so fixtures know if the test failed)."""
    outcome = yield
    report = outcome.get_result()
    setattr(item, f'rep_{report.when}', report)


@pytest.fixture
def graph(tmp_path, request):
    """Yield a :class:`~driveby_bringup.local_graph.LocalGraph` on a private domain; stop it after."""
    from driveby_bringup.local_graph import LocalGraph
    g = LocalGraph(log_dir=tmp_path / 'graph')
    try:
        yield g
    finally:
        codes = g.stop()
        failed = getattr(request.node, 'rep_call', None)
        if failed is not None and failed.failed:
            for name, proc in g.processes.items():
                print(f'----- {name} (exit code {codes[name]}) -----')
                print(proc.output(last=60))


class RosProbe:
    """An rclpy node in its own context on ``domain_id``, spun by the test."""

    def __init__(self, domain_id, name='graph_test_probe'):
        import rclpy
        from driveby_ros.runtime import make_executor
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)

    def spin_for(self, seconds):
        """Spin for ``seconds`` of wall time."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def spin_until(self, predicate, timeout_s, what, *, graph=None, alive=()):
        """
        Spin until ``predicate()`` is true; fail after ``timeout_s`` saying ``what``.

        With ``graph`` and ``alive`` (process names), fail early if one of them exits.
        """
        deadline = time.monotonic() + timeout_s
        last_check = 0.0
        while not predicate():
            now = time.monotonic()
            if now > deadline:
                pytest.fail(f'timed out after {timeout_s:g} s waiting for {what}')
            if graph is not None and now - last_check > 0.5:
                last_check = now
                graph.sample_shm()
                if alive:
                    graph.check_alive(*alive)
            # drain for a while between checks: one spin_once handles one callback
            until = now + 0.05
            while time.monotonic() < until:
                self.executor.spin_once(timeout_sec=0.01)

    def call(self, client, request, timeout_s, what):
        """Call a service and return its response (fails after ``timeout_s``)."""
        if not client.wait_for_service(timeout_sec=timeout_s):
            pytest.fail(f'service for {what} not available after {timeout_s:g} s')
        future = client.call_async(request)
        self.spin_until(future.done, timeout_s, what)
        return future.result()

    def set_parameter(self, node_name, name, value, timeout_s=10.0):
        """Set one parameter of a remote node; return its ``SetParametersResult``."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        client = self.node.create_client(SetParameters, f'/{node_name}/set_parameters')
        try:
            request = SetParameters.Request()
            request.parameters = [Parameter(name, value=value).to_parameter_msg()]
            response = self.call(client, request, timeout_s, f'{node_name}/set_parameters')
            return response.results[0]
        finally:
            self.node.destroy_client(client)

    def close(self):
        """Destroy the node and shut the context down."""
        import rclpy
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def ros_probe(graph):
    """Yield a :class:`RosProbe` on the graph's domain (closed after the test)."""
    probe = RosProbe(graph.domain_id)
    try:
        yield probe
    finally:
        probe.close()
