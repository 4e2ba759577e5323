"""ament_python package of the traction-control stack (colcon or pip)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "traction_control"
NODES = []  # filled as nodes land: (executable name, module)

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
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
