# The paper's example (Sec. 1): both arms stretch forward while the CoM stays where it is;
# the support legs lean back to compensate the arms' mass.
name: stretch_arms
robot: talos
dt: 0.005
base_limb: left_foot
controller: {kp: 1.0, kc: 6.0}
limits: {position: true, velocity: true}
phases:
  - duration: 2.0
    support: double
    targets:
      - {limb: left_hand, offset: [0.3, 0.0, 0.1]}
      - {limb: right_hand, offset: [0.3, 0.0, 0.1]}
  - duration: 1.0
    support: double
