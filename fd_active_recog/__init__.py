"""Active 3D object recognition with Fourier descriptors of silhouettes (ROS-free core)."""

__version__ = "0.1.0"
