"""wbqp: whole-body balance control of humanoid robots.

The CoM Jacobian with fully specified embedded motions (FSEM) of "On the balancing control
of humanoid robot", its posture/walking controller, and a strict-priority QP that adds joint
limits to it.
"""

__version__ = "0.1.0"
