# Unitree G1 walks 0.5 m forward in 10 cm steps.
name: walk_g1
robot: g1
dt: 0.005
# k_p 4, k_c 8: with k_p 1 this walk fell open loop on MuJoCo at 3 s and ran 54 mm RMS
# off p_d closed loop; with these gains it stands both ways (docs/physics.md). The
# kinematic multibody ZMP is 15.5 mm RMS off p_d (19.3 with k_p 1).
controller: {kp: 4.0, kc: 8.0}
phases:
  - walk:
      distance: 0.5
      step_length: 0.1
      step_height: 0.03
      single_support_time: 0.6
      double_support_time: 0.1
