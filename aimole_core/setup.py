"""Build script of the ament_python package ``aimole_core`` (colcon build, or pip for the venv)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "aimole_core"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="AI-MOLE maintainers",
    maintainer_email="maintainers@aimole-project.org",
    description="AI-MOLE for MIMO systems: Gaussian-process dynamics models and autonomous norm-optimal iterative learning control (pure Python, no ROS).",
    license="Apache-2.0",
    entry_points={"console_scripts": []},
)
