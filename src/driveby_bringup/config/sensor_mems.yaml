# Sensor preset 'mems': ADXL355-class MEMS accelerometer (the default of vehicle_sensor_node).
# The values of vehicle_sensor.accelerometer.PRESETS['mems'] (a test keeps them equal);
# Applied after vehicle_sensor.yaml (and drive.yaml): make demo SENSOR=mems, or
# ros2 run vehicle_sensor vehicle_sensor_node --ros-args --params-file <share>/config/vehicle_sensor.yaml
#   --params-file <share>/config/sensor_mems.yaml
/vehicle_sensor_node:
  ros__parameters:
    accelerometer:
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
