"""Walking: footsteps (footsteps.py), ZMP and CoM planners (lipm.py, Eq. 26), the walk phase
as references over time (walk.py)."""
