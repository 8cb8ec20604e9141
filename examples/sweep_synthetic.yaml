# A dry run of the sweep machinery: the closed-form stand-in runner (no physics engine),
# so it checks a cluster, a kill and a resume in seconds. Not a rover model.
#   rover-dyn sweep examples/sweep_synthetic.yaml --out out/sweep_synthetic
name: synthetic-dry-run
seed: 11
base:
  soil: jfr2007
  duration_s: 5.0
  dt: 0.01
  wheel_speed_rad_s: 0.4
grid:
  steer_deg: [0, 10, 20, 30]
  slope_deg: {start: 0, stop: 35, num: 8}
random:
  samples: 2
  soil.c: {dist: uniform, low: 500, high: 1200}          # [Pa]
  soil.phi_deg: {dist: normal, mean: 35, std: 3, low: 25, high: 45}
metrics: [final_x_m, final_y_m, turning_radius_m, mean_slip, max_sinkage_m, stuck, energy_J]
runner: rover_dyn.sweep.runner:synthetic_run
runner_options: {sleep_s: 0.01}
