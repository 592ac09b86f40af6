"""ament_python package definition of fd_active_recog."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "fd_active_recog"

# Each executable is exposed twice: a hyphenated console script for a plain venv, and the
# underscore name that `ros2 run fd_active_recog <exe>` finds in lib/fd_active_recog/.
EXECUTABLES = {
    "fd-active-recog": "fd_active_recog.cli:main",
    "fd-recognizer": "fd_active_recog.ros.recognizer_node:main",
    "recognizer": "fd_active_recog.ros.recognizer_node:main",
    "fd-virtual-camera": "fd_active_recog.ros.virtual_camera_node:main",
    "virtual_camera": "fd_active_recog.ros.virtual_camera_node:main",
    "bag_recorder": "fd_active_recog.ros.bag_nodes:recorder_main",
    "fd-sim-arm": "fd_active_recog.sim.arm_driver_node:main",
    "sim_arm": "fd_active_recog.sim.arm_driver_node:main",
}

setup(
    name=PACKAGE,
    version="0.1.0",
    # One package root, so that `colcon build --symlink-install` (setup.py develop) can link it.
    # The simulator's Python side is fd_active_recog.sim; its robot description stays in the
    # top-level sim/ folder and installs to share/, where paths.installed_file finds it.
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.xml")),
        (f"share/{PACKAGE}/sim/urdf", glob("sim/urdf/*.urdf")),
    ],
    install_requires=["setuptools", "numpy", "scipy", "numba", "fast-simplification", "opencv-python-headless",
                      "trimesh", "pycollada", "pyrender", "pybullet", "rosbags", "PyYAML", "tqdm"],
    extras_require={"test": ["pytest", "hypothesis"]},
    zip_safe=False,  # numba caches the compiled renderer beside its source (objects/outline_kernel.py)
    maintainer="fd_active_recog developers",
    maintainer_email="dev@fd-active-recog.invalid",
    description="Active 3D object recognition with Fourier descriptors and next-best-view planning.",
    license="Apache-2.0",
    entry_points={"console_scripts": [f"{name} = {target}" for name, target in EXECUTABLES.items()]},
)
