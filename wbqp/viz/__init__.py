"""Seeing runs: matplotlib plots (`plots`); the meshcat viewer lands with the viewer issue."""
