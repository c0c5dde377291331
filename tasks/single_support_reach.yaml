# Shift the CoM over the left foot, lift the right foot, reach forward with the right hand
# while standing on one leg, then bring hand and foot back.
name: single_support_reach
robot: talos
dt: 0.005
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
