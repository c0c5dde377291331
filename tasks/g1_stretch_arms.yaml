# The paper's example on Unitree G1: both arms stretch forward, the CoM stays where it is.
name: g1_stretch_arms
robot: g1
dt: 0.005
phases:
  - duration: 2.0
    support: double
    targets:
      - {limb: left_hand, offset: [0.12, 0.0, 0.05]}
      - {limb: right_hand, offset: [0.12, 0.0, 0.05]}
  - duration: 1.0
    support: double
