# Yang, Li & Chang (seed paper), Sec. 5: simply supported bridge, one sprung mass, smooth road.
name: paper_joints
description: Paper case (one sprung mass, 2 m/s, smooth road) with 10 mm x 0.3 m expansion joints at both supports.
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
approach_m: 5.0
exit_m: 5.0
dt_s: 0.001
gravity_m_s2: 9.81
roughness: {road_class: none}
joints: {height_m: 0.01, length_m: 0.3}
traffic: {enabled: false}
seed: 0
redraw_per_pass: false
