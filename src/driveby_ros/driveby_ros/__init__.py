"""ROS 2 runtime of the nodes: run_node, typed parameters, message conversion, QoS."""
