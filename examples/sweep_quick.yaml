# The smallest real sweep (runs in the test suite): 1 s rollouts of rover4, two steering
# angles, two integrators at dt = 5 ms: the explicit rk4 is beyond its stability limit
# there (about 2 ms on soil), diverges, and is recorded as a failed run.
#   rover-dyn sweep examples/sweep_quick.yaml --out out/sweep_quick --workers 2
name: quick
seed: 1
base:
  urdf: ../urdf/rover4.urdf     # relative to this file (else to the current directory)
  soil: jfr2007
  duration_s: 1.0
  dt: 0.005
  settle_s: 0.2
  wheel_speed_rad_s: 0.4
grid:
  steer_deg: [0, 20]
  integrator: [semi_implicit, rk4]
random:
  samples: 1
  soil.c: {dist: uniform, low: 600, high: 1000}
metrics: [final_x_m, final_y_m, final_yaw_deg, turning_radius_m, mean_slip, max_sinkage_m, stuck, energy_J]
