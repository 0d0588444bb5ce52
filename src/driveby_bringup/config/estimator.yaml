# Parameters of modeshape_estimator_node: what a deployment sets for its bridge and vehicle.
# Every other estimator parameter (filter_order, min_snr, envelope_factor, passage.* ...)
# keeps its default from EstimatorConfig; list them with `ros2 param describe` or the README.
# Doubles must be written with a decimal point (30.0, not 30): ROS parameters are typed.
/modeshape_estimator_node:
  ros__parameters:
    bridge_length_m: 30.0
    modes: 3
    grid_points: 21             # the 21 nodes of the paper's 20-element mesh
    vehicle_frequency_hz: 0.0   # 0 = identify it from the off-bridge margins
    reference: simply_supported # none, simply_supported or scenario:<name or YAML path>
    output_dir: ''              # '' = publish only; else a folder per passage
    qos_depth: 5000             # KEEP_LAST depth when backpressure is false
    backpressure: true          # the source waits (simulator, play); false: a real vehicle
    lag_warn_s: 5.0             # warn when the input is this far behind the clock, s
    max_passages: 0             # 0 = run forever
    idle_flush_s: 3.0
    diagnostics_period_s: 1.0
    shape_scale_m: 1.0
    marker_frame_id: bridge
    bag_storage: mcap
