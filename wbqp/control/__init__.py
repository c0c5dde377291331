"""The posture/walking controller (Eq. 30, 39) and its stability analysis (Eq. 31-38)."""
