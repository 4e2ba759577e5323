"""The sources build with `colcon build` as on a full ROS 2 Jazzy install, and what colcon
installs runs.

colcon and its ROS extensions come from PyPI (config/requirements-colcon.txt, installed by
``make setup`` beside the venv); the venv is the underlay that a ROS 2 install would be
(ament_cmake, rosidl, rclpy, the message packages). colcon builds msgs/traction_msgs with
ament_cmake and rosidl, and src/traction_control as an ament_python package through its
setup.py and setup.cfg, into an install space of its own; the checks are what `ros2 run`
and launch rely on there.
"""

from __future__ import annotations

import json
import os
import stat
import subprocess
from pathlib import Path

import pytest

from test_ros_ament_layout import NODES, PACKAGE, clean_env

MSG_PACKAGE = "traction_msgs"


@pytest.fixture(scope="module")
def colcon_install(repo: Path, prefix: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``colcon build`` of both packages in a fresh workspace; returns its install space."""
    site = prefix / "colcon"
    assert (site / "colcon_ros").is_dir(), f"{site}: colcon missing, run make setup"
    workspace = tmp_path_factory.mktemp("colcon_ws")
    env = clean_env()
    env.update(PYTHONPATH=str(site), AMENT_PREFIX_PATH=str(prefix), CMAKE_PREFIX_PATH=str(prefix),
               PATH=f"{prefix / 'bin'}{os.pathsep}{env.get('PATH', '')}")
    completed = subprocess.run(
        [str(prefix / "bin" / "python"), "-m", "colcon", "build",
         "--base-paths", str(repo / "msgs"), str(repo / "src" / PACKAGE),
         "--build-base", str(workspace / "build"), "--install-base", str(workspace / "install"),
         "--event-handlers", "console_direct-",
         "--cmake-args", f"-DPython3_EXECUTABLE={prefix / 'bin' / 'python'}"],
        cwd=workspace, env=env, capture_output=True, text=True, timeout=600, check=False)
    assert completed.returncode == 0, completed.stdout[-3000:] + completed.stderr[-3000:]
    for package in (MSG_PACKAGE, PACKAGE):
        assert f"Finished <<< {package}" in completed.stdout, completed.stdout[-2000:]
    return workspace / "install"


def _in_install(install: Path, prefix: Path, command: str) -> subprocess.CompletedProcess:
    """Run ``command`` in a shell that sourced the install space over the venv underlay, as
    a user does with ``source install/setup.bash`` over /opt/ros/jazzy."""
    env = clean_env()
    env.update(AMENT_PREFIX_PATH=str(prefix), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_DOMAIN_ID="97", PATH=f"{prefix / 'bin'}{os.pathsep}{env.get('PATH', '')}")
    env.pop("PYTHONPATH", None)
    env.pop("TRACTION_CONFIG_DIR", None)
    return subprocess.run(["sh", "-c", f". '{install / 'setup.sh'}' && {command}"], env=env,
                          capture_output=True, text=True, timeout=120, check=False)


@pytest.mark.parametrize(("name", "module"), NODES, ids=[name for name, _ in NODES])
def test_colcon_installs_every_node_executable(colcon_install: Path, prefix: Path,
                                               name: str, module: str) -> None:
    executable = colcon_install / PACKAGE / "lib" / PACKAGE / name
    assert executable.is_file(), f"{executable} missing (setup.cfg install_scripts?)"
    assert executable.stat().st_mode & stat.S_IXUSR
    shebang = executable.read_text(encoding="utf-8").splitlines()[0]
    assert shebang == f"#!{prefix / 'bin' / 'python'}"
    assert f"'console_scripts','{name}'" in executable.read_text(encoding="utf-8")


def test_colcon_install_has_the_index_package_xml_launch_and_config(repo: Path,
                                                                    colcon_install: Path) -> None:
    for package in (PACKAGE, MSG_PACKAGE):
        share = colcon_install / package / "share"
        assert (share / "ament_index" / "resource_index" / "packages" / package).is_file()
        assert (share / package / "package.xml").is_file()
    share = colcon_install / PACKAGE / "share" / PACKAGE
    assert (share / "launch" / "traction_control.launch.py").is_file()
    assert sorted(p.name for p in (share / "config").iterdir()) == sorted(
        p.name for p in (repo / "config").iterdir())
    msgs = colcon_install / MSG_PACKAGE / "share" / MSG_PACKAGE / "msg"
    assert sorted(p.name for p in msgs.glob("*.msg")) == sorted(
        p.name for p in (repo / "msgs" / MSG_PACKAGE / "msg").glob("*.msg"))


def test_sourced_install_resolves_packages_and_messages_to_the_install_space(
        colcon_install: Path, prefix: Path) -> None:
    code = ("import traction_control, traction_msgs.msg as m; "
            "from ament_index_python.packages import get_package_share_directory as share; "
            "m.TorqueCommand(torque_mod=1.0); "
            "print(traction_control.__file__, m.__file__, share('traction_control'), "
            "share('traction_msgs'))")
    completed = _in_install(colcon_install, prefix, f"python -c \"{code}\"")
    assert completed.returncode == 0, completed.stderr
    paths = [Path(p) for p in completed.stdout.split()]
    assert paths[0].is_relative_to(colcon_install / PACKAGE), paths[0]
    assert paths[1].is_relative_to(colcon_install / MSG_PACKAGE), paths[1]
    assert paths[2] == colcon_install / PACKAGE / "share" / PACKAGE
    assert paths[3] == colcon_install / MSG_PACKAGE / "share" / MSG_PACKAGE


def test_installed_traction_finds_its_installed_configuration(colcon_install: Path,
                                                             prefix: Path,
                                                             tmp_path: Path) -> None:
    """No TRACTION_CONFIG_DIR: the package imported from the install space reads the
    configuration from that install's share directory, and a run writes its results."""
    traction = colcon_install / PACKAGE / "lib" / PACKAGE / "traction"
    code = ("from traction_control.paths import config_dir; print(config_dir())")
    found = _in_install(colcon_install, prefix, f"python -c \"{code}\"")
    assert found.returncode == 0, found.stderr
    assert Path(found.stdout.strip()) == colcon_install / PACKAGE / "share" / PACKAGE / "config"
    ran = _in_install(colcon_install, prefix,
                      f"'{traction}' sim --scenario step-mu --controller passive "
                      f"--preset experiment --quiet --out '{tmp_path}'")
    assert ran.returncode == 0, ran.stderr
    metrics = json.loads((tmp_path / "metrics.json").read_text(encoding="utf-8"))
    assert metrics["peak_slip_fr"] > 0.7 and metrics["steps"] > 80


def test_installed_node_runs_and_refuses_a_bad_parameter(colcon_install: Path,
                                                         prefix: Path) -> None:
    node = colcon_install / PACKAGE / "lib" / PACKAGE / "state_estimator"
    helped = _in_install(colcon_install, prefix, f"'{node}' --help")
    assert helped.returncode == 0 and "state_estimator" in helped.stdout, helped.stderr
    refused = _in_install(colcon_install, prefix,
                          f"'{node}' --ros-args -p input_timeout_s:=-1.0")
    assert refused.returncode == 2, (refused.returncode, refused.stderr)
    assert "input_timeout_s" in refused.stderr and "out of range" in refused.stderr
