# Talos walks 0.6 m forward: footsteps, ZMP planner, CoM planner (Eq. 26), the posture
# controller (Eq. 30) on the multibody ZMP.
name: walk
robot: talos
dt: 0.005
controller: {kp: 1.0, kc: 6.0}
phases:
  - walk:
      distance: 0.6
      step_length: 0.15
      step_height: 0.04
      single_support_time: 0.7
      double_support_time: 0.1
