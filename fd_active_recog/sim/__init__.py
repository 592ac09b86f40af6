"""The simulated robot: the driver node of a pybullet RX90-like arm with a rendered flange camera.

Its robot description lives in the top-level sim/ folder (sim/urdf/rx90.urdf), installed to
share/fd_active_recog/sim/.
"""
