# Shift the CoM over the left foot, lift the right foot, reach forward with the right hand
# while standing on one leg, then bring hand and foot back.
name: single_support_reach
robot: talos
dt: 0.005
# k_p 4: on MuJoCo, in closed loop, the CoP stays 3 mm RMS off p_d (33 mm with k_p 1,
# where the sensed ZMP's feedback is too weak for the swing of the lifted leg)
controller: {kp: 4.0, kc: 6.0}
phases:
  - duration: 2.0
    support: double
    com: {over: left_foot}
  - duration: 1.0
    support: left
    targets:
      - {limb: right_foot, offset: [0.0, 0.0, 0.05]}
  - duration: 1.5
    support: left
    targets:
      - {limb: right_hand, offset: [0.25, 0.0, 0.1]}
  - duration: 1.5
    support: left
    targets:
      - {limb: right_hand, offset: [-0.25, 0.0, -0.1]}
      - {limb: right_foot, offset: [0.0, 0.0, -0.05]}
  - duration: 0.5
    support: double
