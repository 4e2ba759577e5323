"""The venv prefix has the ament layout `ros2 run` and launch expect, and its executables run.

`ros2 run traction_control <node>` finds ``<prefix>/lib/traction_control/<node>`` for a
package registered in ``<prefix>/share/ament_index/resource_index/packages``; colcon makes
this from setup.py, ``make setup`` makes it in the venv (src/setup/install_ament_layout.py).
"""

from __future__ import annotations

import ast
import importlib.util
import os
import re
import stat
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PACKAGE = "traction_control"
SETUP_PY = REPO / "src" / PACKAGE / "setup.py"
STACK_NODES = {"plant_simulator", "state_estimator", "state_predictor", "friction_map_server",
               "nmpc_controller"}


def setup_py_nodes() -> list[tuple[str, str]]:
    """NODES from setup.py, read without running it."""
    tree = ast.parse(SETUP_PY.read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "NODES"
                                                 for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError(f"{SETUP_PY}: no NODES = [...]")


NODES = setup_py_nodes()


def clean_env() -> dict[str, str]:
    """The environment of a fresh shell: no library path, the bootstrapper not yet run."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("LD_LIBRARY_PATH", "_ROS_WHEELS_BOOTSTRAP_COMPLETE")}
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


def module_exists(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:  # a parent package is missing
        return False


def test_nodes_list_has_the_stack() -> None:
    assert STACK_NODES <= {name for name, _ in NODES}
    assert all(module.startswith(f"{PACKAGE}.nodes.") for _, module in NODES)


@pytest.mark.parametrize("package_xml", ["src/traction_control/package.xml",
                                         "msgs/traction_msgs/package.xml"])
def test_package_xml_is_valid_for_catkin_pkg(package_xml: str) -> None:
    """colcon and rosdep read package.xml with catkin_pkg, which also checks the e-mails."""
    from catkin_pkg.package import parse_package

    package = parse_package(REPO / package_xml)
    package.validate()
    assert package.package_format == 3
    assert package.name == Path(package_xml).parent.name


def test_package_registered_in_ament_index(prefix: Path) -> None:
    index = prefix / "share" / "ament_index" / "resource_index"
    assert (index / "packages" / PACKAGE).is_file()
    assert (index / "packages" / "traction_msgs").is_file()
    interfaces = (index / "rosidl_interfaces" / "traction_msgs").read_text().split()
    expected = sorted(f"msg/{p.name}" for p in (REPO / "msgs/traction_msgs/msg").glob("*.msg"))
    assert sorted(i for i in interfaces if i.endswith(".msg")) == expected


def test_ament_index_python_finds_the_package(prefix: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    assert Path(get_package_prefix(PACKAGE)) == prefix
    assert Path(get_package_share_directory(PACKAGE)) == prefix / "share" / PACKAGE


def test_share_has_package_xml_config_and_launch(prefix: Path) -> None:
    share = prefix / "share" / PACKAGE
    package_xml = share / "package.xml"
    root = ET.parse(package_xml).getroot()
    assert (root.tag, root.get("format"), root.findtext("name")) == ("package", "3", PACKAGE)
    assert package_xml.read_bytes() == (REPO / "src" / PACKAGE / "package.xml").read_bytes()
    config = share / "config"
    assert (config / "vehicle.yaml").is_file()
    assert sorted(p.name for p in config.iterdir()) == sorted(
        p.name for p in (REPO / "config").iterdir())
    assert (share / "launch").is_dir()


@pytest.mark.parametrize(("name", "module"), NODES, ids=[name for name, _ in NODES])
def test_executable_wrapper(prefix: Path, venv_python: Path, name: str, module: str) -> None:
    wrapper = prefix / "lib" / PACKAGE / name
    assert wrapper.is_file(), f"{wrapper} missing: run make setup"
    mode = wrapper.stat().st_mode
    assert mode & stat.S_IXUSR and os.access(wrapper, os.X_OK), f"{wrapper} not executable"
    lines = wrapper.read_text(encoding="utf-8").splitlines()
    assert lines[0] == f"#!{venv_python}"
    targets = [m[1] for line in lines if (m := re.fullmatch(r"from (\S+) import main", line))]
    assert targets == [module], f"{wrapper} runs {targets}, NODES says {module}"


@pytest.mark.parametrize(("name", "module"), NODES, ids=[name for name, _ in NODES])
def test_executable_wrapper_runs(prefix: Path, name: str, module: str) -> None:
    """Run ``lib/traction_control/<node> --help`` as `ros2 run` would, from a clean shell.

    While the node's module does not exist the wrapper must fail on exactly that module (so it
    resolves the right one). Once it exists, the node's main() must honour --help: print its
    usage and exit 0 without spinning.
    """
    wrapper = prefix / "lib" / PACKAGE / name
    completed = subprocess.run([str(wrapper), "--help"], env=clean_env(), capture_output=True,
                               text=True, timeout=60, check=False)
    if module_exists(module):
        assert completed.returncode == 0, (
            f"{wrapper} --help exited {completed.returncode}:\n{completed.stderr}")
    else:
        assert completed.returncode != 0
        found = re.search(r"ModuleNotFoundError: No module named '([\w.]+)'", completed.stderr)
        assert found, f"expected ModuleNotFoundError, got:\n{completed.stderr}"
        missing = found[1]
        assert module == missing or module.startswith(missing + "."), (
            f"{wrapper} failed on module {missing!r}, not on {module!r}")


def test_pytest_process_was_bootstrapped(prefix: Path) -> None:
    """The ros_wheels_bootstrapper .pth re-ran this interpreter with LD_LIBRARY_PATH set."""
    assert os.environ.get("_ROS_WHEELS_BOOTSTRAP_COMPLETE") == "1"
    assert str(prefix / "lib") in os.environ["LD_LIBRARY_PATH"].split(os.pathsep)


def test_venv_python_imports_rclpy_from_a_clean_shell(venv_python: Path) -> None:
    code = ("import rclpy, traction_msgs.msg, std_msgs.msg, sensor_msgs.msg, "
            "diagnostic_msgs.msg, rosgraph_msgs.msg, builtin_interfaces.msg; "
            "rclpy.init(); rclpy.shutdown(); print('ok')")
    completed = subprocess.run([str(venv_python), "-c", code], env=clean_env(),
                               capture_output=True, text=True, timeout=60, check=False)
    assert (completed.returncode, completed.stdout.strip()) == (0, "ok"), completed.stderr


def test_script_with_venv_shebang_imports_rclpy(venv_python: Path, prefix: Path,
                                                 tmp_path: Path) -> None:
    """A script started through its shebang, as the wrappers are, gets the ROS libraries."""
    script = tmp_path / "probe"
    script.write_text(f"#!{venv_python}\n"
                      "import os, sys\n"
                      "import rclpy\n"
                      "from traction_msgs.msg import TorqueCommand\n"
                      "from rclpy.serialization import serialize_message\n"
                      "serialize_message(TorqueCommand(torque_mod=1.0))\n"
                      "print(os.environ['LD_LIBRARY_PATH'], sys.argv[1:])\n")
    script.chmod(0o755)
    completed = subprocess.run([str(script), "--flag"], env=clean_env(), capture_output=True,
                               text=True, timeout=60, check=False)
    assert completed.returncode == 0, completed.stderr
    assert str(prefix / "lib") in completed.stdout.split()[0].split(os.pathsep)
    assert completed.stdout.strip().endswith("['--flag']")
