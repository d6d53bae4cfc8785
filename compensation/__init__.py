"""Servo side: axis servo models, digital twin, tracking and contour error, pre-warp strategies.

Works on plain arrays (time and axis commands); imports only :mod:`kinematics`.
"""
