# Gains x disturbance seeds on the disturbed walk, kinematic (`wbqp run`): the stability map
# of docs/sweeps.md.   wbqp sweep examples/sweep_gains.yaml --out gains.parquet --plots out
task: ../tasks/walk_disturbed.yaml
mode: run
solver: qp
grid:
  controller.kp: [0.0, 1.0, 2.0, 4.0, 6.0, 8.0]
  controller.kc: [2.0, 4.0, 6.0, 8.0, 12.0]
  disturbance.seed: [1, 2, 3]
