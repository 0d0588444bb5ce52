# Yang, Li & Chang (seed paper), Sec. 5: simply supported bridge, one sprung mass, smooth road.
name: paper_rough_a
description: Paper Sec. 5.4, 2 m/s on an ISO 8608 class A road (0.01-10 cycles/m), faded in over the first 10 m of a 20 m approach.
bridge:
  length_m: 30.0
  youngs_modulus_pa: 27.5e+9
  second_moment_m4: 0.175
  mass_per_length_kg_m: 1000.0
  n_elements: 20
  supports:
    - {x_m: 0.0, kind: pinned}
    - {x_m: 30.0, kind: pinned}
  damping: null
vehicle:
  axles:
    - {mass_kg: 1000.0, stiffness_n_m: 170000.0, damping_n_s_m: 0.0}
  offsets_m: [0.0]
speed_m_s: 2.0
speed_variation: 0.0
speed_variation_cycles: 1.0
approach_m: 20.0
exit_m: 5.0
dt_s: 0.001
gravity_m_s2: 9.81
roughness: {road_class: A, band_cycles_m: [0.01, 10.0], ramp_m: 10.0}
traffic: {enabled: false}
seed: 0
redraw_per_pass: false
