"""Build script of the ament_python package ``scara_task`` (colcon build, or pip for the venv)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "scara_task"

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
    description="The injection task of the two-joint SCARA: joint names, limits, kinematics, reference motions and the needle-tip error (pure Python; neither ROS nor the simulator).",
    license="Apache-2.0",
    entry_points={"console_scripts": []},
)
