"""Build script of the ament_python package ``sim_scara`` (colcon build, or pip for the venv)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "sim_scara"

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
    description="Simulated two-joint SCARA arm (Lagrange dynamics, friction, limits, encoder noise), and its ROS 2 node.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["scara_sim = sim_scara.scara_sim_node:main"]},
)
