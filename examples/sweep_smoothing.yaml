# The hands out of reach with acceleration limits and gentle braking, with and without jerk
# limits and the dynamics filter, kinematic: the shipped hands' row of docs/qp.md ("With jerk
# limits and the dynamics filter"), max_zmp_error_m 12.1, 16.5, 14.1 and 9.3 mm.
#   wbqp sweep examples/sweep_smoothing.yaml --out smoothing.parquet
task: ../tasks/hands_out_of_reach.yaml
mode: run
solver: qp
grid:
  limits.acceleration: [20.0]
  limits.braking: [2.0]
  limits.jerk: [0.0, 2000.0]
  controller.dynamics_filter: [0, 1]
