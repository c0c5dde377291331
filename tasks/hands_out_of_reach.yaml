# Both hands 0.6 m forward and 0.3 m up: out of reach, as a new user would try. The arms'
# joint limits bind on most ticks (the QP's bounds-active path; `wbqp bench` times it);
# the hands' targets are reported unmet, the contacts and the balance are kept.
name: hands_out_of_reach
robot: talos
dt: 0.005
phases:
  - duration: 2.0
    support: double
    targets:
      - {limb: left_hand, offset: [0.6, 0.0, 0.3]}
      - {limb: right_hand, offset: [0.6, 0.0, 0.3]}
