"""The robot-controller launch file names only executables and parameters that exist.

``ros2 launch`` (the ``launch`` packages) is not installable here, so the file is read as Python
source: every ``launch_ros.actions.Node`` must name a console script that the package's
``setup.py`` declares (and whose target function exists), and every parameter given in the
parameter file ``config/aimole.yaml`` or inline in the launch file must be one the node really
declares. The declared parameters come from the nodes themselves, constructed in-process with
the parameter file, which also shows that the file's values reach the nodes.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import yaml

import rclpy  # noqa: E402  (required: a missing one must fail, not skip)

ROOT = Path(__file__).resolve().parents[1]
LAUNCH_FILE = ROOT / "aimole_ros" / "launch" / "aimole.launch.py"
PARAMETER_FILE = ROOT / "aimole_ros" / "config" / "aimole.yaml"


def _literal_keywords(call: ast.Call) -> dict[str, object]:
    """Keyword arguments of a call whose values are literals (others map to the AST node)."""
    values = {}
    for keyword in call.keywords:
        try:
            values[keyword.arg] = ast.literal_eval(keyword.value)
        except ValueError:
            values[keyword.arg] = keyword.value
    return values


def launch_nodes() -> list[dict[str, object]]:
    """The ``Node(...)`` actions of the launch file with their keyword arguments."""
    tree = ast.parse(LAUNCH_FILE.read_text(), filename=str(LAUNCH_FILE))
    nodes = []
    for call in ast.walk(tree):
        if isinstance(call, ast.Call) and isinstance(call.func, ast.Name) and call.func.id == "Node":
            keywords = _literal_keywords(call)
            inline = {}
            parameters = call.keywords[[k.arg for k in call.keywords].index("parameters")].value
            for item in parameters.elts:
                if isinstance(item, ast.Dict):  # names only: a value may be a launch argument
                    inline.update({ast.literal_eval(key): value for key, value in zip(item.keys, item.values)})
            keywords["inline_parameters"] = inline
            nodes.append(keywords)
    return nodes


def console_scripts(package: str) -> dict[str, str]:
    """``name -> module:function`` of the console scripts in a package's ``setup.py``."""
    setup_py = ROOT / package / "setup.py"
    tree = ast.parse(setup_py.read_text(), filename=str(setup_py))
    for call in ast.walk(tree):
        if isinstance(call, ast.Call) and getattr(call.func, "id", None) == "setup":
            entry_points = _literal_keywords(call)["entry_points"]
            return dict(
                (part.strip() for part in line.split("=", 1)) for line in entry_points["console_scripts"]
            )
    raise AssertionError(f"no setup() call in {setup_py}")


def test_launch_file_defines_the_launch_entry_point():
    tree = ast.parse(LAUNCH_FILE.read_text())
    functions = {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}
    assert "generate_launch_description" in functions


def test_every_node_names_a_declared_executable_that_exists():
    nodes = launch_nodes()
    assert {(n["package"], n["executable"]) for n in nodes} == {
        ("sim_scara", "scara_sim"),
        ("aimole_ros", "recorder"),
        ("aimole_ros", "learner"),
        ("aimole_ros", "watchdog"),
        ("aimole_ros", "trial_manager"),
    }
    for node in nodes:
        scripts = console_scripts(node["package"])
        assert node["executable"] in scripts, f"{node['executable']} not in {node['package']}/setup.py"
        module, function = scripts[node["executable"]].split(":")
        assert callable(getattr(importlib.import_module(module), function))
    setup_cfg = (ROOT / "aimole_ros" / "setup.cfg").read_text()
    assert "install_scripts=$base/lib/aimole_ros" in setup_cfg  # where `ros2 run` looks


def _constructed_node(executable: str):
    """The node object the executable would run, built in the current rclpy context."""
    if executable == "learner":
        from aimole_ros.learner_node import LearnerNode

        return LearnerNode()
    if executable == "trial_manager":
        from aimole_ros.trial_manager_node import TrialManagerNode

        return TrialManagerNode()
    if executable == "recorder":
        from aimole_ros.recorder_node import RecorderNode

        return RecorderNode()
    if executable == "watchdog":
        from aimole_ros.watchdog_node import WatchdogNode

        return WatchdogNode()
    if executable == "scara_sim":
        from sim_scara.scara_sim_node import ScaraSimNode

        return ScaraSimNode()
    raise AssertionError(f"unknown executable {executable}")


def test_every_parameter_in_the_file_and_the_launch_file_is_declared(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the recorder opens its default bag folder here
    file_parameters = {
        node: section["ros__parameters"] for node, section in yaml.safe_load(PARAMETER_FILE.read_text()).items()
    }
    nodes = launch_nodes()
    assert set(file_parameters) <= {n["name"] for n in nodes}, "parameter file names an unknown node"
    rclpy.init(args=["test", "--ros-args", "--params-file", str(PARAMETER_FILE)])
    try:
        for launched in nodes:
            node = _constructed_node(launched["executable"])
            try:
                assert node.get_name() == launched["name"]
                for name, value in file_parameters.get(launched["name"], {}).items():
                    assert node.has_parameter(name), f"{launched['name']} does not declare {name}"
                    actual = node.get_parameter(name).value
                    actual = list(actual) if isinstance(value, list) else actual
                    assert actual == value, f"{launched['name']}.{name} is {actual}, the file says {value}"
                for name in launched["inline_parameters"]:
                    assert node.has_parameter(name), f"{launched['name']} does not declare {name}"
            finally:
                node.destroy_node()
    finally:
        rclpy.shutdown()


def test_every_node_parameter_is_described_read_only_and_ranged(tmp_path, monkeypatch):
    """``ros2 param describe`` shows text and range; ``ros2 param set`` mid-run is refused."""
    from rclpy.parameter import Parameter

    monkeypatch.chdir(tmp_path)  # the recorder opens its default bag folder here
    rclpy.init(args=["test", "--ros-args", "--params-file", str(PARAMETER_FILE)])
    try:
        for launched in launch_nodes():
            node = _constructed_node(launched["executable"])
            try:
                names = [n for n in node._parameters if n != "use_sim_time"]  # rclpy's own
                assert names, launched["name"]
                for name in names:
                    described = node.describe_parameter(name)
                    where = f"{launched['name']}.{name}"
                    assert described.description and described.read_only, where
                    value = node._parameters[name].value  # None if unset (first_trials)
                    if isinstance(value, (int, float)) and not isinstance(value, bool):
                        ranges = described.floating_point_range or described.integer_range
                        assert ranges and ranges[0].from_value <= value <= ranges[0].to_value, where
                refused = node.set_parameters([Parameter(names[0], value=node.get_parameter(
                    names[0]).value)])
                assert not refused[0].successful and "read-only" in refused[0].reason
            finally:
                node.destroy_node()
    finally:
        rclpy.shutdown()
