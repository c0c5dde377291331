# Lower the CoM by 35 cm with both feet on the ground, then stand back up: the knees reach
# their limits on the way down (the QP's bounds-active path; `wbqp bench` times it).
name: deep_squat
robot: talos
dt: 0.005
phases:
  - duration: 2.0
    support: double
    com: {offset: [0.0, 0.0, -0.35]}
  - duration: 2.0
    support: double
    com: {offset: [0.0, 0.0, 0.35]}
