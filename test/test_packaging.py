"""The ament_python package: colcon build installs the executables where `ros2 run` finds them."""

import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_package_xml_declares_format_3_and_dependencies():
    root = ET.parse(ROOT / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == "fd_active_recog"
    deps = {e.text for e in root.iter() if e.tag.endswith("depend")}
    assert {"rclpy", "std_srvs", "sensor_msgs", "geometry_msgs", "python3-numpy", "python3-pytest"} <= deps
    assert root.find("export/build_type").text == "ament_python"


@pytest.mark.parametrize("symlink", [False, True], ids=["copy", "symlink-install"])
def test_colcon_build_installs_executables(tmp_path, symlink):
    colcon = shutil.which("colcon") or str(Path(sys.executable).with_name("colcon"))
    if not Path(colcon).exists():
        pytest.fail("colcon is not installed (./run.sh setup installs it)")
    src = tmp_path / "src" / "fd_active_recog"
    shutil.copytree(
        ROOT, src,
        ignore=shutil.ignore_patterns(".venv", ".git", "build", "install", "log", "*.egg-info", "__pycache__"),
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith("COLCON")}
    subprocess.run(
        [colcon, "--log-base", str(tmp_path / "log"), "build", "--base-paths", str(tmp_path / "src"),
         "--build-base", str(tmp_path / "build"), "--install-base", str(tmp_path / "install"),
         *(["--symlink-install"] if symlink else [])],
        check=True, cwd=tmp_path, env=env, capture_output=True, timeout=300,
    )
    prefix = tmp_path / "install" / "fd_active_recog"
    exe = prefix / "lib" / "fd_active_recog" / "fd-active-recog"
    assert exe.is_file() and os.access(exe, os.X_OK)
    for name in ("recognizer", "virtual_camera", "sim_arm", "bag_recorder", "fd-recognizer", "fd-virtual-camera",
                 "fd-sim-arm"):
        assert os.access(prefix / "lib" / "fd_active_recog" / name, os.X_OK), name
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "fd_active_recog").is_file()
    assert (prefix / "share" / "fd_active_recog" / "config" / "objects.yaml").is_file()
    assert (prefix / "share" / "fd_active_recog" / "sim" / "urdf" / "rx90.urdf").is_file()
    site = next(prefix.glob("lib/python3*/site-packages"))
    if symlink:
        # A symlink install runs the package from its build folder (colcon's setup scripts put it
        # on PYTHONPATH), which links back to the sources.
        link = next(site.glob("*.egg-link"))
        site = Path(link.read_text().splitlines()[0])
    # The simulator imports from the install (not from this checkout) and finds its robot description.
    probe = "import fd_active_recog.sim.scene as s; print(s.__file__); print(s.URDF.is_file())"
    out = subprocess.run([sys.executable, "-c", probe], env={**env, "PYTHONPATH": str(site)}, capture_output=True,
                         text=True, check=True, cwd=tmp_path)
    module, found = out.stdout.split()[-2:]
    assert module.startswith(str(tmp_path)) and found == "True", out.stdout
    out = subprocess.run(
        [str(exe), "build-db", "--help"], env={**env, "PYTHONPATH": str(site)}, capture_output=True, text=True,
        check=True, cwd=tmp_path,
    )
    assert "--views" in out.stdout
    # The installed package finds its bundled config in the install's share folder (a ROS install
    # has no checkout around it), and every executable reads its own command line.
    probe = ("import fd_active_recog, fd_active_recog.cli as c; "
             "print(fd_active_recog.__file__); print(c.default_config_path())")
    out = subprocess.run([sys.executable, "-c", probe], env={**env, "PYTHONPATH": str(site)}, capture_output=True,
                         text=True, check=True, cwd=tmp_path)
    module, config = out.stdout.split()
    if module.startswith(str(prefix)):  # (an editable install of the checkout can shadow it)
        assert config == str(prefix / "share" / "fd_active_recog" / "config" / "objects.yaml")
    out = subprocess.run([str(prefix / "lib" / "fd_active_recog" / "bag_recorder"), "--help"],
                         env={**env, "PYTHONPATH": str(site)}, capture_output=True, text=True, cwd=tmp_path,
                         timeout=60)
    assert out.returncode == 0 and "--segment-seconds" in out.stdout
    assert not list(tmp_path.glob("fd_bag_*"))  # --help records nothing
