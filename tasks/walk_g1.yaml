# Unitree G1 lowers its CoM by 10 cm, then walks 0.5 m forward in 10 cm steps.
name: walk_g1
robot: g1
dt: 0.005
# k_p 4, k_c 8 (with k_p 1 this walk fell open loop on MuJoCo at 3 s). On MuJoCo, closed
# loop (docs/physics.md): standing straight, with 0.1 s of double support and no dynamics
# filter, the CoP ran 50 mm RMS off p_d, at the edge of the 6 cm soles; crouched by 10 cm,
# with 0.3 s of double support, 2 cm steps and the dynamics filter, 10.8 mm, 5.9 mm inside.
# The foot force gain is 1e-4 m/(s N): the G1 weighs 33 kg, a third of Talos, whose walk
# uses 6e-5. Open loop (`wbqp sim --open-loop`) this walk falls at 3.5 s; standing
# straight it stood, 80 mm RMS off p_d.
controller: {kp: 4.0, kc: 8.0, dynamics_filter: 1, force_gain: 1.0e-4}
phases:
  - duration: 1.0
    support: double
    com: {offset: [0.0, 0.0, -0.1]}
  - walk:
      distance: 0.5
      step_length: 0.1
      step_height: 0.02
      single_support_time: 0.6
      double_support_time: 0.3
