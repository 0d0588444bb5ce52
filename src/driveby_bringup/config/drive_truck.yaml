# A truck drive (drive_truck.launch.py, or drive.launch.py params_file:=<this file>): the
# seed paper's 30 m bridge crossed at 2 m/s by the 12 t two-axle truck of bridge_sim's
# scenario `truck`, its four accelerometers measured, the estimator fitting the bridge's
# modes with the truck's model (node parameter `vehicle`): shapes, unloaded frequencies.
/bridge_sim_node:
  ros__parameters:
    scenario: truck             # publishes /bridge_sim/NAME/imu for each accelerometer
    wait_for_subscribers: 1     # vehicle_sensor_node
    wait_timeout_s: 30.0
/vehicle_sensor_node:
  ros__parameters:
    use_sim_time: true
    accelerometers: [body_front, body_rear, axle_front, axle_rear]   # the scenario's names
    qos_depth: 5000             # publisher history = 5 s at 1 kHz: a busy subscriber catches up
    backpressure: true          # lossless: the simulator waits for the chain's slowest reader
/modeshape_estimator_node:
  ros__parameters:
    use_sim_time: true
    bridge_length_m: 30.0
    vehicle: scenario:truck     # two-axle model; passages cut on /vehicle/body_front/imu
    reference: scenario:truck   # MAC against the FE modes of the simulated bridge
    backpressure: true          # lossless: the simulator waits when the estimator lags
