"""``aimole serve`` as a user runs it: the nodes start, any action client learns, Ctrl-C stops.

The command runs as its own process (``python -m aimole_ros.cli serve``); the client is a plain
rclpy ``ActionClient`` written against ``aimole_msgs/action/LearnMotion``, and the bag is read
with ``rosbags``. (Its own module: the nodes of ``test_ros_action.py`` must not share its
domain while it runs.)
"""

from __future__ import annotations

import select
import signal
import subprocess
import sys
import time

import pytest
from aimole_msgs.action import LearnMotion
from rclpy.action import ActionClient
from rosbags.highlevel import AnyReader

from aimole_ros.experiment import experiment_environment
from ros_harness import Probe
from test_ros_action import SWEEP, _goal, _trajectory

pytestmark = pytest.mark.timeout(240)


def test_aimole_serve_serves_goals_until_ctrl_c_and_exits_130_with_zero_torque(tmp_path):
    run_dir = tmp_path / "run"
    serve = subprocess.Popen([sys.executable, "-m", "aimole_ros.cli", "serve", "--output", str(run_dir)],
                             env=experiment_environment(), stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    try:
        deadline = time.monotonic() + 90.0
        while not any("serving /aimole/learn_motion" in line for line in lines):
            assert time.monotonic() < deadline and serve.poll() is None, "".join(lines)
            if select.select([serve.stdout], [], [], 1.0)[0]:
                lines.append(serve.stdout.readline())
        with Probe("serve_client") as probe:
            client = ActionClient(probe.node, LearnMotion, "/aimole/learn_motion")
            assert client.wait_for_server(timeout_sec=30.0)
            feedback: list = []
            sent = client.send_goal_async(_goal("served", _trajectory(SWEEP), 2),
                                          feedback_callback=lambda msg: feedback.append(msg.feedback))
            assert probe.spin_until(sent.done, 30.0) and sent.result().accepted
            answer = sent.result().get_result_async()
            assert probe.spin_until(answer.done, 120.0)
            assert answer.result().result.success, answer.result().result.message
            assert probe.spin_until(lambda: len(feedback) == 2, 10.0)
        serve.send_signal(signal.SIGINT)
        rest, _ = serve.communicate(timeout=60)
    finally:
        if serve.poll() is None:
            serve.kill()
    output = "".join(lines) + rest
    assert serve.returncode == 130, output
    assert "interrupted" in output and str(run_dir.resolve()) in output
    with AnyReader([run_dir / "bag"]) as reader:
        commands = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()
                    if c.topic == "/effort_controller/commands"]
        results = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()
                   if c.topic == "/aimole/trial_result"]
    assert [(r.reference_name, r.trial_index, r.aborted) for r in results] == [
        ("served", 0, False), ("served", 1, False)]
    assert list(commands[-1].data) == [0.0, 0.0]  # the arm is left unpowered
    assert (run_dir / "summary.json").is_file()

