"""The simulated robot: a pybullet RX90-like arm with a rendered camera (installed as fd_active_recog.sim)."""
