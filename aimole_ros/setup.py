"""Build script of the ament_python package ``aimole_ros`` (colcon build, or pip for the venv)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "aimole_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/launch", glob("launch/*.launch.py")),
        ("share/" + PACKAGE + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="AI-MOLE maintainers",
    maintainer_email="maintainers@aimole-project.org",
    description="ROS 2 nodes and tools of AI-MOLE: learner, trial manager, MCAP recorder, replay and the aimole command.",
    license="Apache-2.0",
    entry_points={"console_scripts": [
        "learner = aimole_ros.learner_node:main",
        "trial_manager = aimole_ros.trial_manager_node:main",
        "recorder = aimole_ros.recorder_node:main",
        "learned_input = aimole_ros.learned_input_node:main",
        "aimole = aimole_ros.cli:main",
    ]},
)
