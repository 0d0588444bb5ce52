# Parameters of vehicle_sensor_node (see `ros2 param describe` or the README for ranges).
# Doubles must be written with a decimal point (1000.0, not 1000): ROS parameters are typed.
/vehicle_sensor_node:
  ros__parameters:
    seed: 0                     # accelerometer k: seed + k
    accelerometers: ['']        # [''] = one sensor; [front, rear] = /bridge_sim/front/imu ...
    input_rate_hz: 0.0          # 0 = measure from the first /bridge_sim/imu stamps
    rate_check_samples: 20
    gap_factor: 1.5
    jump_back_s: 0.5            # a stamp this far back starts a new stream
    lag_warn_s: 0.5
    qos_depth: 5000             # 5 s at 1 kHz
    queue_s: 0.0                # > 0: depth = queue_s x input_rate_hz (real vehicle)
    backpressure: true          # the source waits (simulator, play); false: a real vehicle
    imu_frame_id: vehicle_imu
    odom_frame_id: bridge
    child_frame_id: vehicle
    accelerometer:              # ADXL355-class MEMS accelerometer
      ideal: false
      output_rate_hz: 1000.0
      anti_alias_cutoff_ratio: 0.25
      anti_alias_order: 8
      noise_density_ug_rthz: 25.0
      bias_ug: 500.0
      bias_walk_ug_rts: 2.0
      scale_factor_error: 0.001
      range_g: 2.0
      resolution_bits: 20
      dropout_probability: 0.0
      dropout_burst_samples: 1
    position:
      ideal: false
      rate_hz: 50.0
      noise_m: 0.01
      speed_noise_m_s: 0.01
      latency_s: 0.0
