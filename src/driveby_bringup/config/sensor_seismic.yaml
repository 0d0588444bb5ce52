# Sensor preset 'seismic': seismic-grade force-balance accelerometer: 0.1 ug/sqrt(Hz), +/-2 g, 24 bit.
# The values of vehicle_sensor.accelerometer.PRESETS['seismic'] (a test keeps them equal);
# Applied after vehicle_sensor.yaml (and drive.yaml): make demo SENSOR=seismic, or
# ros2 run vehicle_sensor vehicle_sensor_node --ros-args --params-file <share>/config/vehicle_sensor.yaml
#   --params-file <share>/config/sensor_seismic.yaml
/vehicle_sensor_node:
  ros__parameters:
    accelerometer:
      ideal: false
      output_rate_hz: 1000.0
      anti_alias_cutoff_ratio: 0.25
      anti_alias_order: 8
      noise_density_ug_rthz: 0.1
      bias_ug: 50.0
      bias_walk_ug_rts: 0.1
      scale_factor_error: 0.0005
      range_g: 2.0
      resolution_bits: 24
      dropout_probability: 0.0
      dropout_burst_samples: 1
