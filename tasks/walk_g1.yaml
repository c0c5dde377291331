# Unitree G1 walks 0.5 m forward in 10 cm steps.
name: walk_g1
robot: g1
dt: 0.005
controller: {kp: 1.0, kc: 6.0}
phases:
  - walk:
      distance: 0.5
      step_length: 0.1
      step_height: 0.03
      single_support_time: 0.6
      double_support_time: 0.1
