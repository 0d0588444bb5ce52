# Seed paper bridge (Sec. 5) made realistic: 2 % damping, excited by random traffic (issue 9).
name: paper_damped_traffic
description: Paper bridge with 2 % Rayleigh damping (modes 1-2) kept vibrating by Poisson traffic in both directions (0.3 vehicles/s per lane, 800-2000 kg, 8-15 m/s, 30 s spin-up); 2 m/s test vehicle, smooth road; a new independent traffic draw for every pass_index.
bridge:
  length_m: 30.0
  youngs_modulus_pa: 27.5e+9
  second_moment_m4: 0.175
  mass_per_length_kg_m: 1000.0
  n_elements: 20
  supports:
    - {x_m: 0.0, kind: pinned}
    - {x_m: 30.0, kind: pinned}
  damping: {ratios: [0.02, 0.02], modes: [1, 2]}
vehicle:
  axles:
    - {mass_kg: 1000.0, stiffness_n_m: 170000.0, damping_n_s_m: 0.0}
  offsets_m: [0.0]
speed_m_s: 2.0
speed_variation: 0.0
speed_variation_cycles: 1.0
approach_m: 5.0
exit_m: 5.0
dt_s: 0.001
gravity_m_s2: 9.81
roughness: {road_class: none}
traffic: {enabled: false}
traffic_stream:
  rate_per_lane_hz: 0.3
  lanes: [forward, reverse]
  mass_range_kg: [800.0, 2000.0]
  frequency_range_hz: [1.5, 3.0]
  damping_ratio: 0.1
  speed_range_m_s: [8.0, 15.0]
  spinup_s: 30.0
  lead_m: 5.0
ambient: {psd_n2_per_m_hz: 0.0}
seed: 0
redraw_per_pass: true
