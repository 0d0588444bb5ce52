# Yang, Li & Chang (seed paper), Sec. 5: simply supported bridge, one sprung mass, smooth road.
name: paper_ambient
description: Paper bridge with 2 % Rayleigh damping (modes 1-2) kept vibrating by an ambient deck load (0.1 N^2/(m Hz), deck rms ~1e-3 m/s^2), 2 m/s, smooth road.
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
ambient: {psd_n2_per_m_hz: 0.1, band_hz: [0.5, 50.0], spinup_s: 20.0}
seed: 0
redraw_per_pass: false
