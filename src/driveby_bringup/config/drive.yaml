# The simulated drive (drive.launch.py `params_file`, nav2 pattern): one file with a section
# per node, applied after each package's own defaults (config/<node>.yaml). This one is the
# seed paper's case: 30 m simply supported bridge, 2 m/s, smooth road, default MEMS sensor.
/bridge_sim_node:
  ros__parameters:
    scenario: paper_2ms
    wait_for_subscribers: 1     # vehicle_sensor_node
    wait_timeout_s: 30.0
/vehicle_sensor_node:
  ros__parameters:
    use_sim_time: true
    accelerometers: ['']        # the scenario's accelerometer names, e.g. [front, rear]
    qos_depth: 5000             # publisher history = 5 s at 1 kHz: a busy subscriber catches up
    backpressure: true          # lossless: the simulator waits for the chain's slowest reader
/modeshape_estimator_node:
  ros__parameters:
    use_sim_time: true
    bridge_length_m: 30.0
    vehicle_frequency_hz: 2.0751    # the test vehicle: sqrt(170 kN/m / 1000 kg) / (2 pi)
    reference: scenario:paper_2ms   # MAC against the FE modes of the simulated bridge
    backpressure: true              # lossless: the simulator waits when the estimator lags
