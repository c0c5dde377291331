"""Compiled kernels (numba), by the mathematics they hold; each is checked against numpy
or pinocchio in tests/."""
