# Steering, slope and soil uncertainty on the seed's test bed (urdf/rover4.urdf): 5 s
# rollouts, 4 steering angles x 4 slopes x 4 soil draws = 64 runs (about 0.5 s each on
# one core). At 30° the rover slides back: the stuck / not-stuck envelope in plots/.
#   rover-dyn sweep examples/sweep_steer_soil.yaml --out out/sweep_steer_soil
# Re-run the same command to resume; add --scheduler tcp://HOST:8786 to use a Dask cluster.
name: steer-slope-soil
seed: 2026
base:
  urdf: ../urdf/rover4.urdf     # relative to this file (else to the current directory)
  soil: jfr2007
  duration_s: 5.0
  dt: 0.002
  integrator: implicit
  settle_s: 0.5
  wheel_speed_rad_s: 0.4
grid:
  steer_deg: [0, 10, 20, 30]
  slope_deg: [0, 10, 20, 30]
random:
  samples: 4
  soil.c: {dist: uniform, low: 400, high: 1200}                       # [Pa]
  soil.phi_deg: {dist: normal, mean: 37.2, std: 2.0, low: 30, high: 45}
  soil.k_phi: {dist: loguniform, low: 4.0e5, high: 1.6e6}             # [N/m^(n+2)]
metrics: [final_x_m, final_y_m, final_yaw_deg, turning_radius_m, mean_slip, mean_slip_angle_deg,
          max_sinkage_m, stuck, energy_J]
