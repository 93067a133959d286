name: crater-earth
description: Figs 5-7 - the shallow crater (4 m wide, 8 cm deep; stiff non-deformable
  rims grading to a soft, very deformable centre) on Earth.
gravity: 9.81
robot:
  body_mass_kg: 4.0
  foot_mass_kg: 0.5
  leg_rest_length_m: 0.3
  leg_stiffness_N_per_m: 12000.0
  leg_damping_Ns_per_m: 3.0
  torque_limit_Nm: 10.0
contact:
  n: 1.5
  c_a: 0.2
  impact_end_force_N: null
  stick_speed_mps: 0.0001
  cell_size_m: 0.01
terrain:
  kind: crater
  soil: stiff
  length_m: 40.0
  x_start_m: -2.0
  slope_deg: 0.0
  max_inclination_deg: 2.0
  seed: 0
  correlation_m: 0.25
  rim_soil: stiff
  centre_soil:
    k_g: 80000.0
    mu_s: 0.5
    mu_c: 0.4
    a: 2.0
    beta: 1.0
  width_m: 4.0
  depth_m: 0.08
  centre_x_m: 4.0
  path: ''
initial:
  height_m: 0.32
  speed_mps: 0.6
  x_m: 0.0
  vertical_speed_mps: 0.0
  leg_angle_rad: 0.0
driver:
  kp_Nm_per_rad: 144.0
  kd_Nms_per_rad: 4.8
thresholds: null
sensors:
  rate_hz: 1000.0
  force_std_N: 0.2
  leg_angle_resolution_rad: 0.0003834951969714103
  leg_length_resolution_m: 1.0e-05
  leg_angle_rate_std: 0.01
  leg_length_rate_std: 0.001
  accel_std_mps2: 0.05
  accel_bias_max_mps2: 0.02
  gyro_std_radps: 0.005
  gyro_bias_max_radps: 0.001
integrator:
  rtol: 1.0e-07
  atol: 1.0e-09
  fall_height_m: 0.12
  max_stance_s: 1.0
controller:
  kind: xmp
  speed_mps: 0.6
  clearance_m: 0.32
commands: []
duration_s: 11.0
seed: 0
