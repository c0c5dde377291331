# Talos walks 0.6 m forward: footsteps, ZMP planner, CoM planner (Eq. 26), the posture
# controller (Eq. 30) on the multibody ZMP.
name: walk
robot: talos
dt: 0.005
# k_p 4: the ZMP feedback strong enough that the swing leg's momentum does not drag the
# multibody ZMP off p_d (8.8 mm RMS kinematically, 19 mm with k_p 1); stable by the exact
# condition 0 <= k_p < k_c, k_c dt < 2 (docs/stability.md), though past the Lyapunov
# bound (38). On MuJoCo, at the timing of 0.7 s and 0.1 s, the CoP was then 26 mm RMS off
# p_d in closed loop, 45 mm with k_p 1 (docs/physics.md). The dynamics filter (one pass)
# corrects c_d for the multibody ZMP's departure from the LIPM: kinematically the ZMP
# then stays within 1.1 mm RMS of p_d (9.4 without); on MuJoCo, with the foot force gain
# doubled to 6e-5 m/(s N) (good from 4.5e-5 to 7e-5), the closed loop runs 12.3 mm RMS
# off p_d (22.4 mm before both; 16.3 with the filter alone).
controller: {kp: 4.0, kc: 6.0, dynamics_filter: 1, force_gain: 6.0e-5}
phases:
  - walk:
      distance: 0.6
      step_length: 0.15
      step_height: 0.04
      single_support_time: 0.8   # 0.7 and 0.1 before the physics round: on MuJoCo the
      double_support_time: 0.2   # closed loop then ran 25.7 mm RMS off p_d, now 22.4
