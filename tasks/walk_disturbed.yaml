# The 0.6 m walk with a bounded disturbance on the CoM velocity (Eq. 27): |eps| <= 2 cm/s,
# |eps'| <= 10 cm/s^2. The summary compares the largest errors e_c, e_p with the ultimate
# bound that the Lyapunov inequality (38) predicts for these bounds.
name: walk_disturbed
robot: talos
dt: 0.005
controller: {kp: 1.0, kc: 6.0}
disturbance: {amplitude: 0.02, rate: 0.1, seed: 7}
phases:
  - walk:
      distance: 0.6
      step_length: 0.15
      step_height: 0.04
      single_support_time: 0.7
      double_support_time: 0.1
