# The seed paper's bridge (Yang, Li & Chang, Sec. 5) crossed by a two-axle vehicle.
name: van_rough_b_4ms
description: Light two-axle van (2.3 t), 4 m/s, ISO 8608 class B road faded in over 10 m of a 20 m approach.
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
# Light panel van, 2.3 t laden to kerb weight: 2.0 t body with its centre of gravity 1.35 m
# behind the front axle (55 % of the body on the front axle), 3.0 m wheelbase, pitch inertia
# 4,400 kg m^2 (dynamic index k^2 / (a b) = 0.98), 150 kg per axle. Soft suspension: ride
# rates give body modes of 1.3-1.4 Hz and damping ratios near 0.25, as for passenger cars
# and vans (Gillespie, Fundamentals of Vehicle Dynamics, 1992, ch. 5: 1-1.5 Hz, 0.2-0.4);
# tyres 200 kN/m each, two per axle (light-truck radials, Wong, Theory of Ground Vehicles,
# ch. 1), 200 N s/m; wheel hop ~9 Hz.
vehicle:
  model: two_axle
  body_mass_kg: 2000.0
  pitch_inertia_kg_m2: 4400.0
  axles:
    - {position_m: 1.35, mass_kg: 150.0, suspension_stiffness_n_m: 9.0e+4,
       suspension_damping_n_s_m: 4500.0, tyre_stiffness_n_m: 4.0e+5, tyre_damping_n_s_m: 200.0}
    - {position_m: -1.65, mass_kg: 150.0, suspension_stiffness_n_m: 8.0e+4,
       suspension_damping_n_s_m: 3900.0, tyre_stiffness_n_m: 4.0e+5, tyre_damping_n_s_m: 200.0}
  accelerometers:
    - {name: body_front, on: body, position_m: 1.35}
    - {name: body_rear, on: body, position_m: -1.65}
    - {name: axle_front, on: axle, axle: 0}
    - {name: axle_rear, on: axle, axle: 1}
speed_m_s: 4.0
speed_variation: 0.0
speed_variation_cycles: 1.0
approach_m: 20.0
exit_m: 5.0
dt_s: 0.001
gravity_m_s2: 9.81
roughness: {road_class: B, band_cycles_m: [0.01, 10.0], ramp_m: 10.0}
traffic: {enabled: false}
seed: 0
redraw_per_pass: false
