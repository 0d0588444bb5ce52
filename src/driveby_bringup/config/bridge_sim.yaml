# Parameters of bridge_sim_node (`ros2 param describe /bridge_sim_node <name>` for ranges).
# Doubles must be written with a decimal point (2.0, not 2): ROS parameters are typed.
/bridge_sim_node:
  ros__parameters:
    scenario: paper_2ms         # name (bridge_sim/scenarios/*.yaml) or path of a scenario YAML
    speed_m_s: 0.0              # 0 = the scenario's speed (paper: 2 m/s)
    roughness: ''               # '' = the scenario's; none or ISO 8608 class A-H
    traffic: ''                 # '' = the scenario's; none or paper (Table 2)
    seed: -1                    # -1 = the scenario's seed
    passes: 1
    redraw_per_pass: false
    real_time_factor: 1.0       # asked; slower readers lower the achieved one (logged)
    odom_rate_hz: 100.0
    clock_rate_hz: 100.0
    start_time_s: 1.0
    publish_period_s: 0.001     # each 1 kHz sample at its own millisecond
    qos_depth: 10000            # writer history (10 s at 1 kHz), >= 2 x max_unacked
    max_unacked: 5000           # flow control: wait for acknowledgements beyond this
    wait_for_subscribers: 1     # the sensor node; 0 = start at once
    wait_timeout_s: 30.0
    settle_s: 0.5
    progress_period_s: 2.0
    imu_frame_id: vehicle_imu
    odom_frame_id: bridge
    child_frame_id: vehicle
