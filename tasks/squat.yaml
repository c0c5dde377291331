# Lower the CoM by 10 cm with both feet on the ground, hold, and stand back up.
name: squat
robot: talos
dt: 0.005
phases:
  - duration: 2.0
    support: double
    com: {offset: [0.0, 0.0, -0.10]}
  - duration: 0.5
    support: double
  - duration: 2.0
    support: double
    com: {offset: [0.0, 0.0, 0.10]}
