# The seed paper's bridge (Yang, Li & Chang, Sec. 5) crossed by a two-axle vehicle.
name: truck_joints
description: Heavy two-axle truck (12 t), 2 m/s, smooth road, 10 mm x 0.3 m expansion joints at both supports.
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
# Heavy two-axle truck, 12 t in all: 10 t body (pitch inertia 20,000 kg m^2, radius of
# gyration 1.41 m), two 1 t axles 2 m ahead of and behind the centre of gravity, suspension
# and tyres 1 MN/m and 10 kN s/m per axle (rigid-ground modes: bounce 1.55 Hz, pitch 2.14 Hz,
# axle hop 7.3 and 7.5 Hz).
vehicle:
  model: two_axle
  body_mass_kg: 10000.0
  pitch_inertia_kg_m2: 20000.0
  axles:
    - {position_m: 2.0, mass_kg: 1000.0, suspension_stiffness_n_m: 1.0e+6,
       suspension_damping_n_s_m: 1.0e+4, tyre_stiffness_n_m: 1.0e+6, tyre_damping_n_s_m: 1.0e+4}
    - {position_m: -2.0, mass_kg: 1000.0, suspension_stiffness_n_m: 1.0e+6,
       suspension_damping_n_s_m: 1.0e+4, tyre_stiffness_n_m: 1.0e+6, tyre_damping_n_s_m: 1.0e+4}
  accelerometers:
    - {name: body_front, on: body, position_m: 2.0}
    - {name: body_rear, on: body, position_m: -2.0}
    - {name: axle_front, on: axle, axle: 0}
    - {name: axle_rear, on: axle, axle: 1}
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
