"""ament_python package of the traction-control stack (colcon or pip).

``NODES`` is the one list of the stack's rclpy nodes: colcon installs each as
``lib/traction_control/<name>`` through the console_scripts below and setup.cfg, and
``src/setup/install_ament_layout.py`` reads the same list (with ``ast``, without running this
file) to make that layout in the project venv. Keep it a literal list of string pairs.
"""

import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "traction_control"

# (executable name, module whose main() runs the node)
NODES = [
    ("plant_simulator", "traction_control.nodes.plant_simulator"),
    ("state_estimator", "traction_control.nodes.state_estimator"),
    ("state_predictor", "traction_control.nodes.state_predictor"),
    ("friction_map_server", "traction_control.nodes.friction_map_server"),
    ("nmpc_controller", "traction_control.nodes.nmpc_controller"),
    ("v2x_bridge", "traction_control.nodes.v2x_bridge"),
    ("recorder", "traction_control.nodes.recorder"),
    ("traction_stack", "traction_control.nodes.stack"),
]


def tree(source, destination):
    """Return data_files entries installing the files below ``source`` into ``destination``.

    Hidden files and directories (``.gitignore``, ...) are left out.

    ``config`` here is a symlink to the repository's top-level ``config/``, so that the
    configuration reaches ``share/traction_control/config`` under colcon and pip alike.
    """
    entries = []
    for directory, subdirectories, files in os.walk(source):
        subdirectories[:] = sorted(d for d in subdirectories if not d.startswith("."))
        relative = os.path.relpath(directory, source)
        target = destination if relative == "." else f"{destination}/{relative}"
        paths = sorted(os.path.join(directory, f) for f in files if not f.startswith("."))
        if paths:
            entries.append((target, paths))
    return entries


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", sorted(glob("launch/*.py"))),
        *tree("config", f"share/{PACKAGE}/config"),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="traction-control maintainers",
    maintainer_email="maintainers@traction-control.example.org",
    description="Preview-based NMPC traction control (ROS 2 Jazzy, Python)",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [f"{name}={module}:main" for name, module in NODES]
        + ["traction=traction_control.cli:main"],
    },
)
