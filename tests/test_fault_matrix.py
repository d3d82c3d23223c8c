"""Fault injection into a running ``aimole experiment``: real processes, loopback DDS.

Each test injects one fault into the stack ``aimole experiment`` starts and checks, from a
probe on the same domain and from the bag afterwards: the last command on the command topic is
zero torque (and how long after the fault the first zero came), the reason in the log and in the
trial result, a bag that ``rosbags`` opens with every completed trial, and the exit code. The
measured rows go to the fault matrix (:mod:`fault_log`, ``docs/FAULTS.md``).
"""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from aimole_msgs.msg import InputTrajectory, TrialResult
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

import fault_log
from aimole_ros import topics
from aimole_ros.bag import Bag
from aimole_ros.experiment import experiment_environment
from aimole_ros.rig import NODES
from aimole_ros.conversions import InputTrajectoryData, input_trajectory_to_msg
from ros_harness import LOADED_STALE_LIMIT, PARAMETER_FILE, NodeProcesses, Probe

# One rerun: these runs depend on DDS discovery and liveliness timing across half a dozen
# processes, and on a loaded 2-core machine about one fresh-clone run in two met a DDS-level
# miss in one of them (a response or liveliness change not delivered in time). A rerun shows
# in the summary (RERUN); a fault the product does not handle fails both attempts.
pytestmark = [pytest.mark.slow, pytest.mark.timeout(240), pytest.mark.flaky(reruns=1)]
# Longer than Fast DDS's default participant lease (20 s): the frozen learner is dropped.
STALL_S = 22.0


def _child_pid(parent: int, module: str) -> int:
    """Process id of the child of ``parent`` running ``python -m module``."""
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
            command = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == parent and module in command:
            return int(pid)
    raise LookupError(f"no child {module} of {parent}")


class Commands:
    """Every torque command a probe receives, with its arrival time."""

    def __init__(self, probe: Probe) -> None:
        self.received: list[tuple[float, list[float]]] = []
        self.subscription = probe.node.create_subscription(Float64MultiArray, topics.EFFORT_COMMANDS,
                                       lambda m: self.received.append((time.monotonic(), list(m.data))),
                                       topics.STREAM_QOS)

    def nonzero_run(self) -> int:
        """How many non-zero commands arrived since the last zero one."""
        count = 0
        for _, data in reversed(self.received):
            if not any(data):
                break
            count += 1
        return count

    def first_zero_after(self, moment: float) -> float | None:
        """Arrival time of the first zero command after ``moment``."""
        return next((t for t, data in self.received if t > moment and not any(data)), None)


#: ``stale_state_limit`` of the test that detects a dead arm driver by its stale states: 10
#: samples (0.1 s) keeps a loaded machine's late state from ending the trial before the kill.
STALE_TEST_LIMIT = 10


def _tolerant_parameter_file(run_dir: Path) -> Path:
    """The project's parameter file with :data:`LOADED_STALE_LIMIT` for realtime trials."""
    parameters = yaml.safe_load(PARAMETER_FILE.read_text())
    parameters["trial_manager"]["ros__parameters"]["stale_state_limit"] = LOADED_STALE_LIMIT
    path = run_dir.parent / f"{run_dir.name}_parameters.yaml"
    path.write_text(yaml.safe_dump(parameters))
    return path


def _start_realtime_rig(nodes: NodeProcesses, bag_dir: Path, watchdog: bool = False,
                        stale_state_limit: int = LOADED_STALE_LIMIT, duration: float = 2.0,
                        **watchdog_parameters: float) -> tuple:
    """Recorder, realtime simulator, learner, optionally the watchdog (with
    ``watchdog_parameters``), and a trial manager running 3 realtime trials of workspace_sweep
    (``duration`` s), started directly as the launch file does; returns the (simulator,
    learner) processes."""
    nodes.start_node("recorder", "aimole_ros.recorder_node", bag_dir=str(bag_dir))
    sim = nodes.start_node("scara_sim", "sim_scara.scara_sim_node", mode="realtime")
    learner = nodes.start_node("learner", "aimole_ros.learner_node", trials_per_reference=3)
    if watchdog:
        nodes.start_node("watchdog", "aimole_ros.watchdog_node", **watchdog_parameters)
    nodes.start_node("trial_manager", "aimole_ros.trial_manager_node",
                     references=["workspace_sweep"], trials_per_reference=3, duration=duration,
                     timing="realtime", recorder_node="recorder",
                     stale_state_limit=stale_state_limit,
                     **({"watchdog_node": "watchdog"} if watchdog else {}))
    return sim, learner


def _start_experiment(run_dir: Path, *arguments: str) -> subprocess.Popen:
    if "realtime" in arguments:  # not what the tests below are about (see LOADED_STALE_LIMIT)
        arguments = ("--params-file", str(_tolerant_parameter_file(run_dir)), *arguments)
    return subprocess.Popen(
        [sys.executable, "-m", "aimole_ros.cli", "experiment", "--references", "workspace_sweep",
         "--output", str(run_dir), *arguments],
        env=experiment_environment(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _bag(run_dir: Path) -> dict[str, list]:
    """Decoded messages per topic of the run's bag (rosbags must open it)."""
    return _bag_dir(run_dir / "bag")


def _bag_dir(bag_dir: Path) -> dict[str, list]:
    """Decoded messages per topic of a bag (rosbags must open it)."""
    messages: dict[str, list] = {}
    with AnyReader([bag_dir]) as reader:
        for connection, _, raw in reader.messages():
            messages.setdefault(connection.topic, []).append(reader.deserialize(raw, connection.msgtype))
    return messages


def _spin_all(probes: tuple[Probe, ...], done, timeout: float) -> bool:
    """Process the callbacks of several probes in turn until ``done()``: each stamps what it
    receives as it arrives, none waits for another's spin."""
    deadline = time.monotonic() + timeout
    while not done() and time.monotonic() < deadline:
        for probe in probes:
            probe.executor.spin_once(timeout_sec=0.005)
    return done()


def _recorded(bag_dir: Path, topic: str) -> int:
    """How many messages of ``topic`` the closed splits of a bag being written hold."""
    try:  # replaced atomically by the recorder at each split
        info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    except FileNotFoundError:
        return 0
    return sum(t["message_count"] for t in info["topics_with_message_count"]
               if t["topic_metadata"]["name"] == topic)


def test_trial_manager_killed_mid_trial_ends_at_zero_torque_with_an_aborted_record(tmp_path):
    run_dir = tmp_path / "run"
    with Probe("fault_probe") as probe:
        commands = Commands(probe)
        experiment = _start_experiment(run_dir, "--trials", "3", "--timing", "realtime",
                                       "--duration", "2.0")
        try:
            # mid-trial: the streamer has been sending non-zero torques for a while
            streaming = probe.spin_until(
                lambda: commands.nonzero_run() >= 30 or experiment.poll() is not None, 120.0)
            if not streaming or experiment.poll() is not None:  # say why, not just that
                experiment.kill()
                raise AssertionError("no trial streamed:\n" + experiment.communicate(timeout=30)[0])
            streamer = _child_pid(experiment.pid, "aimole_ros.trial_manager_node")
            killed_at = time.monotonic()
            os.kill(streamer, signal.SIGKILL)
            assert probe.spin_until(lambda: commands.first_zero_after(killed_at) is not None, 30.0)
            time_to_zero = commands.first_zero_after(killed_at) - killed_at
            output, _ = experiment.communicate(timeout=120)
        finally:
            if experiment.poll() is None:
                experiment.kill()
    assert experiment.returncode == 1, output
    assert "trial_manager failed (exit code -9)" in output
    assert "aborted:" in output and "torque streamer lost" in output, output
    watchdog_log = (run_dir / "logs" / "watchdog.log").read_text()
    assert "ABORTED: torque streamer lost" in watchdog_log
    bag = _bag(run_dir)
    assert list(bag[topics.EFFORT_COMMANDS][-1].data) == [0.0, 0.0]
    assert commands.received[-1][1] == [0.0, 0.0]
    results = bag[topics.TRIAL_RESULT]
    assert results and results[-1].aborted and "torque streamer lost" in results[-1].abort_reason
    assert [r.trial_index for r in results] == list(range(len(results)))
    assert not any(r.aborted for r in results[:-1])
    applied = int(results[-1].abort_reason.split("applied ")[1].split(" of")[0])
    assert 30 <= applied <= 200  # what was streamed before the kill is kept
    fault_log.record(
        "01_trial_manager_killed", "trial manager SIGKILLed mid-trial (realtime)",
        "watchdog: DDS liveliness of the command publisher lost (lease 0.5 s)",
        "watchdog publishes zero torque and the cut trial as aborted; experiment exit 1",
        round(time_to_zero, 3),
        f"bag opens; {len(results) - 1} completed trials and the aborted one ({applied} samples)")


def test_simulator_killed_mid_trial_realtime_aborts_on_the_stale_state(tmp_path):
    """Nodes started directly (as the launch file does); the arm's driver dies mid-trial."""
    bag_dir = tmp_path / "bag"
    with NodeProcesses(tmp_path) as nodes, Probe("fault_probe") as probe:
        commands = Commands(probe)
        # 4 s trials: the kill must land mid-trial although the probe hears the commands late
        # on a loaded machine (with 2 s it once landed on the trial's last sample)
        sim, _ = _start_realtime_rig(nodes, bag_dir, watchdog=True,
                                     stale_state_limit=STALE_TEST_LIMIT, duration=4.0)
        assert probe.spin_until(lambda: commands.nonzero_run() >= 30, 120.0), nodes.log("trial_manager")
        killed_at = time.monotonic()
        sim.send_signal(signal.SIGKILL)
        assert probe.spin_until(lambda: commands.first_zero_after(killed_at) is not None, 30.0)
        time_to_zero = commands.first_zero_after(killed_at) - killed_at
        assert nodes.wait("trial_manager", 30.0) == 1
        log = nodes.log("trial_manager")
        # the stale state ends the trial; should the trial manager stall past the watchdog's
        # lease meanwhile (seen once in CI, about 1 s), the watchdog's zero ends it first
        ends = ("stale joint state", "watchdog commanded zero torque mid-trial")
        assert any(f"ABORTED: {end}" in log for end in ends) and "zero torque commanded" in log
        nodes.processes["recorder"].send_signal(signal.SIGINT)
        assert nodes.wait("recorder", 30.0) == 0
    assert commands.received[-1][1] == [0.0, 0.0]
    bag = _bag_dir(bag_dir)
    assert list(bag[topics.EFFORT_COMMANDS][-1].data) == [0.0, 0.0]
    results = bag[topics.TRIAL_RESULT]
    assert results[-1].aborted and results[-1].abort_reason.startswith(ends)
    assert not any(r.aborted for r in results[:-1])
    applied = int(results[-1].abort_reason.split("applied ")[1].split(" of")[0])
    assert 30 <= applied < 400  # the rest of the trial was not streamed blind
    fault_log.record(
        "02_simulator_killed", "simulator (arm driver) SIGKILLed mid-trial (realtime, nodes started directly)",
        f"trial manager: no joint state newer than the previous tick's within "
        f"{STALE_TEST_LIMIT} samples (stale_state_limit; default 3)",
        "zero torque, trial published as aborted (stale joint state); trial manager exit 1",
        round(time_to_zero, 3),
        f"bag opens; {len(results) - 1} completed trials and the aborted one ({applied} samples)")


def test_a_trial_manager_stalled_mid_trial_aborts_the_trial_the_watchdog_zeroed(tmp_path):
    """The trial manager frozen (SIGSTOP) past the watchdog's liveliness lease, as a loaded
    machine once held one for a second: the watchdog commands zero at once and says so; the
    trial manager, running again, aborts the trial (the arm did not get its torques) and records
    it itself, before the watchdog's ``record_grace`` ends, so the watchdog writes no second
    record (the grace is long here so that the test resumes on the event, not on a time)."""
    bag_dir = tmp_path / "bag"
    with NodeProcesses(tmp_path) as nodes, Probe("fault_probe") as probe:
        commands = Commands(probe)
        # the stop lasts seconds (the watchdog's lease, its wait for acknowledgements, the
        # test's): a stale-state limit longer than that leaves the end of the trial to the notice
        _start_realtime_rig(nodes, bag_dir, watchdog=True, duration=4.0, record_grace=120.0,
                            stale_state_limit=6000)
        assert probe.spin_until(lambda: commands.nonzero_run() >= 30, 120.0), nodes.log("trial_manager")
        manager = nodes.processes["trial_manager"]
        stopped_at = time.monotonic()
        manager.send_signal(signal.SIGSTOP)
        try:
            # the watchdog's log line comes after its zero and its wait for acknowledgements
            assert probe.spin_until(lambda: "records it within" in nodes.log("watchdog"), 30.0), \
                nodes.log("watchdog")
        finally:
            manager.send_signal(signal.SIGCONT)
        # The zero reaches the command topic's readers. Not awaited while the trial manager is
        # stopped: in one CI run this probe got it not within 30 s of the stop, though the
        # watchdog had published it (why is not established; suspect: the frozen process's
        # shared-memory port; the arm's own command timeout zeroes it meanwhile, scara_sim_node).
        assert probe.spin_until(lambda: commands.first_zero_after(stopped_at) is not None, 30.0), \
            nodes.log("watchdog")
        time_to_zero = commands.first_zero_after(stopped_at) - stopped_at
        assert probe.spin_until(lambda: "recorded by its streamer" in nodes.log("watchdog"), 120.0), \
            nodes.log("watchdog")
        assert nodes.wait("trial_manager", 120.0) == 1, nodes.log("trial_manager")
        nodes.processes["recorder"].send_signal(signal.SIGINT)
        assert nodes.wait("recorder", 30.0) == 0
    assert "ABORTED" not in nodes.log("watchdog")
    assert "ABORTED: watchdog commanded zero torque mid-trial" in nodes.log("trial_manager")
    results = _bag_dir(bag_dir)[topics.TRIAL_RESULT]
    indices = [r.trial_index for r in results]
    assert indices == list(range(len(indices))), indices  # one record per trial: the manager's
    assert results[-1].aborted and results[-1].abort_reason.startswith(
        "watchdog commanded zero torque mid-trial")
    assert not any(r.aborted for r in results[:-1])
    fault_log.record(
        "13_trial_manager_stalled", "trial manager frozen (SIGSTOP) mid-trial past the watchdog's "
        "lease, then resumed (realtime)",
        "watchdog: DDS liveliness of the command publisher lost (lease 0.5 s); trial manager: "
        "the watchdog's notice of its zero",
        "watchdog commands zero torque; the trial manager aborts the trial (the arm got the "
        "zero) and records it; no second record; trial manager exit 1",
        round(time_to_zero, 3),
        f"bag opens; {len(results) - 1} completed trials and the aborted one, one record each")


def test_foreign_publisher_on_the_command_topic_aborts_the_trial_naming_it(tmp_path):
    bag_dir = tmp_path / "bag"
    with NodeProcesses(tmp_path) as nodes, Probe("fault_probe") as probe, Probe("intruder") as intruder:
        commands = Commands(probe)
        _start_realtime_rig(nodes, bag_dir)
        assert probe.spin_until(lambda: commands.nonzero_run() >= 30, 120.0), nodes.log("trial_manager")
        # a second node that commands [1e6, 1e6] N m: ten commands, one per joint state it sees
        foreign = intruder.publisher(Float64MultiArray, topics.EFFORT_COMMANDS, topics.STREAM_QOS)
        sent: list[float] = []

        def shove(_: JointState) -> None:
            if len(sent) < 10 and foreign.get_subscription_count() > 0:
                foreign.publish(Float64MultiArray(data=[1e6, 1e6]))
                sent.append(time.monotonic())

        intruder.node.create_subscription(JointState, topics.JOINT_STATES, shove, topics.STREAM_QOS)
        assert _spin_all((probe, intruder), lambda: len(sent) == 10, 30.0)
        assert _spin_all((probe, intruder), lambda: commands.first_zero_after(sent[0]) is not None,
                         30.0), nodes.log("trial_manager")
        assert nodes.wait("trial_manager", 30.0) == 1
        # every foreign command was sent before the trial manager exited: the last to arrive
        # must be one of its zeros (it holds zero while the intruder stays)
        assert probe.spin_until(lambda: commands.received[-1][1] == [0.0, 0.0], 10.0), \
            commands.received[-5:]
        time_to_zero = commands.first_zero_after(sent[0]) - sent[0]
        log = nodes.log("trial_manager")
        assert "ABORTED: foreign publisher on /effort_controller/commands: /intruder" in log
        nodes.processes["recorder"].send_signal(signal.SIGINT)
        assert nodes.wait("recorder", 30.0) == 0
    assert commands.received[-1][1] == [0.0, 0.0]
    bag = _bag_dir(bag_dir)
    assert list(bag[topics.EFFORT_COMMANDS][-1].data) == [0.0, 0.0]
    results = bag[topics.TRIAL_RESULT]
    assert results[-1].aborted and "/intruder" in results[-1].abort_reason
    assert not any(r.aborted for r in results[:-1])
    fault_log.record(
        "03_foreign_commands", "a second node publishes [1e6, 1e6] N m on the command topic mid-trial",
        "trial manager: a publisher on the command topic that is not itself or the watchdog (graph)",
        "zero torque, trial aborted naming the node (/intruder); trial manager exit 1",
        round(time_to_zero, 3),
        f"bag opens; {len(results) - 1} completed trials and the aborted one")


def test_forged_input_trajectories_are_ignored_and_the_learner_s_are_run(tmp_path):
    bag_dir = tmp_path / "bag"
    experiment_id = "fault-test-id"
    with NodeProcesses(tmp_path) as nodes, Probe("fault_probe") as probe, Probe("forger") as forger:
        references = probe.record(JointTrajectory, topics.REFERENCE, topics.LATCHED_QOS)
        nodes.start_node("recorder", "aimole_ros.recorder_node", bag_dir=str(bag_dir))
        nodes.start_node("scara_sim", "sim_scara.scara_sim_node")
        nodes.start_node("learner", "aimole_ros.learner_node", trials_per_reference=3,
                         experiment_id=experiment_id)
        nodes.start_node("trial_manager", "aimole_ros.trial_manager_node",
                         references=["workspace_sweep"], trials_per_reference=3, duration=0.5,
                         experiment_id=experiment_id, recorder_node="recorder")
        assert probe.spin_until(lambda: len(references) == 1, 60.0), nodes.log("trial_manager")
        name = references[0].header.frame_id
        # each from its own latched publisher; DDS delivers them whenever discovery gets there,
        # so each must be refused whatever trial is awaited then
        forged = {
            "future trial, no id": ("", 2, np.tile([59.0, 24.0], (50, 1))),
            "first trial, another experiment's id": ("other", 0, np.tile([59.0, 24.0], (50, 1))),
            "id copied, 1e6 N m": (experiment_id, 0, np.full((50, 2), 1e6)),
        }
        publishers = []
        for frame_id, index, torques in forged.values():
            publisher = forger.publisher(InputTrajectory, topics.INPUT_TRAJECTORY, topics.LATCHED_QOS)
            msg = input_trajectory_to_msg(InputTrajectoryData(index, name, ("joint1", "joint2"),
                                                              0.01, torques, "forged", 0))
            msg.header.frame_id = frame_id
            publisher.publish(msg)
            publishers.append(publisher)
        assert nodes.wait("trial_manager", 120.0) == 0, nodes.log("trial_manager")
        log = nodes.log("trial_manager")
        nodes.processes["recorder"].send_signal(signal.SIGINT)
        assert nodes.wait("recorder", 30.0) == 0
    # the results as recorded (the trial manager waited for the recorder; a probe's volatile
    # subscription may match the trial manager only after the first results went out)
    bag = _bag_dir(bag_dir)
    results = bag[topics.TRIAL_RESULT]
    assert len(results) == 3
    assert log.count("ignored input trajectory") >= len(forged), log
    assert "exceeds the limit" in log and log.count("not this experiment's") >= 2
    learned = {m.trial_index: np.array(m.data) for m in bag[topics.INPUT_TRAJECTORY]
               if m.header.frame_id == experiment_id
               and m.mode != "forged"}
    for result in results:  # every trial ran the learner's input, none a forged one
        assert not result.aborted
        np.testing.assert_array_equal(np.array(result.input), learned[result.trial_index])
    fault_log.record(
        "04_forged_inputs", "input trajectories from another node: no id, a wrong id, 1e6 N m",
        "trial manager: experiment id in header.frame_id, torque limits (and only the awaited trial)",
        "ignored with a warning each; the experiment runs on, exit 0",
        None, "bag opens; all 3 trials, each with the learner's input")


@pytest.mark.parametrize("stall_s", [5.0, STALL_S])
def test_a_stalled_learner_recovers_or_the_trial_manager_fails_fast(tmp_path, stall_s):
    """The learner frozen (SIGSTOP) after its first input, then resumed: shorter than DDS's
    participant lease it catches up and the experiment completes; longer, DDS drops it and the
    trial manager stops with "learner gone" instead of waiting out ``learner_timeout``."""
    bag_dir = tmp_path / "bag"
    with NodeProcesses(tmp_path) as nodes, Probe("fault_probe") as probe:
        commands = Commands(probe)
        results = probe.record(TrialResult, topics.TRIAL_RESULT, topics.RESULT_QOS)
        inputs = probe.record(InputTrajectory, topics.INPUT_TRAJECTORY, topics.LATCHED_READER_QOS)
        _, learner = _start_realtime_rig(nodes, bag_dir)
        # stopped once trial 0 runs (2 s in realtime: the probe hears it in time, and the
        # learner cannot have the next input ready before trial 0's result)
        assert probe.spin_until(lambda: commands.received, 60.0), nodes.log("trial_manager")
        learner.send_signal(signal.SIGSTOP)
        try:
            assert probe.spin_until(lambda: len(results) == 1, 30.0), nodes.log("trial_manager")
            stalled_at = time.monotonic()
            probe.spin_for(stall_s)  # the fault itself: a frozen learner
        finally:
            learner.send_signal(signal.SIGCONT)
        code = nodes.wait("trial_manager", 120.0)
        ended = time.monotonic() - stalled_at
        probe.spin_until(lambda: commands.received and not any(commands.received[-1][1]), 10.0)
        log = nodes.log("trial_manager")
        nodes.processes["recorder"].send_signal(signal.SIGINT)
        assert nodes.wait("recorder", 30.0) == 0
    bag = _bag_dir(bag_dir)
    recorded = bag[topics.TRIAL_RESULT]
    assert list(bag[topics.EFFORT_COMMANDS][-1].data) == [0.0, 0.0]
    if stall_s < 20.0:
        assert code == 0, log
        assert [r.trial_index for r in recorded] == [0, 1, 2] and not any(r.aborted for r in recorded)
        row = ("the learner catches up (the reliable result is re-sent)", "experiment completes, exit 0",
               "bag opens; all 3 trials")
    else:
        assert code == 1, log
        assert "ABORTED: learner gone" in log and "zero torque commanded" in log
        assert [(r.trial_index, r.aborted) for r in recorded] == [(0, False), (1, True)]
        assert "learner gone" in recorded[-1].abort_reason
        row = ("trial manager: the learner's publisher left the graph (DDS participant lease)",
               f"trial aborted (learner gone) {ended:.0f} s into the stall; exit 1",
               "bag opens; trial 0 and the aborted trial 1")
    fault_log.record(
        f"05_learner_stalled_{stall_s:.0f}s", f"learner frozen (SIGSTOP) for {stall_s:.0f} s during trial 0 (realtime)",
        row[0], row[1], None, row[2])


def _wait_for_line(process: subprocess.Popen, text: str, timeout: float) -> list[str]:
    """Lines of ``process``'s output up to the first that contains ``text``."""
    seen: list[str] = []
    deadline = time.monotonic() + timeout
    while not any(text in line for line in seen):
        assert time.monotonic() < deadline and process.poll() is None, "".join(seen)
        ready, _, _ = select.select([process.stdout], [], [], 1.0)
        if ready:
            seen.append(process.stdout.readline())
    return seen


def test_a_second_experiment_in_the_same_domain_refuses_to_start(tmp_path):
    first_dir, second_dir = tmp_path / "first", tmp_path / "second"
    # a budget it cannot finish while the test runs: it ends by the test's SIGINT only
    first = _start_experiment(first_dir, "--trials", "100000", "--duration", "0.5")
    try:
        seen = _wait_for_line(first, "trial 1:", 120.0)
        second = _start_experiment(second_dir, "--trials", "3", "--duration", "0.5")
        second_output, _ = second.communicate(timeout=120)
        assert first.poll() is None, "the first experiment was disturbed"
        first.send_signal(signal.SIGINT)
        first_output = "".join(seen) + first.communicate(timeout=120)[0]
    finally:
        for process in (first, locals().get("second")):
            if process is not None and process.poll() is None:
                process.kill()
    assert second.returncode == 4, second_output
    assert "another experiment runs in ROS domain" in second_output
    # it names what it saw of the first's nodes (under load discovery may show only some)
    named = [name for name, _ in NODES if f"/{name}" in second_output]
    assert named and "not starting" in second_output, second_output
    assert not (second_dir / "bag").exists()  # it started no node
    assert not any((second_dir / "logs").iterdir())
    assert first.returncode == 130, first_output
    results = _bag(first_dir)[topics.TRIAL_RESULT]
    assert [r.trial_index for r in results] == list(range(len(results)))  # one experiment's only
    fault_log.record(
        "07_two_experiments", "a second aimole experiment started in the domain of a running one",
        "aimole experiment: another experiment's node names on the graph before it starts a node",
        "the second refuses (exit 4), the first runs on undisturbed", None,
        "the first's bag holds its own trials only; the second has none")


def _start_recorder(nodes: NodeProcesses, bag_dir: Path, file_size_limit: int | None = None,
                    **parameters) -> subprocess.Popen:
    """The recorder as the harness starts it, optionally under ``RLIMIT_FSIZE`` (a disk that
    fills up: every write beyond the limit fails with EFBIG, as ENOSPC on a full disk)."""
    if file_size_limit is None:
        return nodes.start_node("recorder", "aimole_ros.recorder_node", bag_dir=str(bag_dir), **parameters)
    import resource

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (file_size_limit, file_size_limit))

    arguments = ["--ros-args", "--params-file", str(PARAMETER_FILE), "-p", f"bag_dir:={bag_dir}"]
    log = open(nodes.log_dir / "recorder.log", "wb")
    nodes._logs["recorder"] = log
    nodes.processes["recorder"] = subprocess.Popen(
        [sys.executable, "-m", "aimole_ros.recorder_node", *arguments], env=nodes._env,
        stdout=log, stderr=subprocess.STDOUT, start_new_session=True, preexec_fn=limit)
    return nodes.processes["recorder"]


@pytest.mark.parametrize("case", ["bag over its quota", "write fails (file-size limit)"])
def test_recorder_out_of_space_stops_the_experiment_and_keeps_the_bag_readable(tmp_path, case):
    bag_dir = tmp_path / "bag"
    with NodeProcesses(tmp_path) as nodes, Probe("fault_probe") as probe:
        commands = Commands(probe)
        if case == "bag over its quota":  # full after the first trial's split
            recorder = _start_recorder(nodes, bag_dir, max_bag_bytes=1)
        else:  # a file may not exceed 60 kB: a write during the first trial fails
            recorder = _start_recorder(nodes, bag_dir, file_size_limit=60_000)
        nodes.start_node("scara_sim", "sim_scara.scara_sim_node")
        nodes.start_node("trial_manager", "aimole_ros.trial_manager_node",
                         references=["workspace_sweep"], trials_per_reference=3, duration=2.0,
                         recorder_node="recorder")
        # the probe hears the trial manager before any trial can run (it waits for the
        # learner): the abort may come before trial 1, right after trial 0's short lockstep
        assert probe.spin_until(lambda: commands.subscription.get_publisher_count() > 0, 60.0)
        nodes.start_node("learner", "aimole_ros.learner_node", trials_per_reference=3)
        assert recorder.wait(timeout=120.0) == 4, nodes.log("recorder")
        assert nodes.wait("trial_manager", 60.0) == 1, nodes.log("trial_manager")
        # the trial manager's last command (zero, also on exit) reaches the probe, which was
        # matched long before, whenever in trial 0 the recorder stopped
        assert probe.spin_until(lambda: commands.received and commands.received[-1][1] == [0.0, 0.0],
                                10.0), commands.received[-3:]
        log = nodes.log("trial_manager")
    recorder_log = nodes.log("recorder")
    assert "recording stopped:" in recorder_log and "Traceback" not in recorder_log
    assert ("max_bag_bytes" if case == "bag over its quota" else "File too large") in recorder_log
    assert "ABORTED: recorder gone" in log and "zero torque commanded" in log
    assert commands.received[-1][1] == [0.0, 0.0]
    assert not (bag_dir / "_open").exists() and not (bag_dir / "metadata.yaml.tmp").exists()
    assert Bag(bag_dir).message_count >= 0  # opens (rosbags), also with no split listed
    kept = _bag_dir(bag_dir).get(topics.TRIAL_RESULT, []) if list(bag_dir.glob("*.mcap")) else []
    assert [r.trial_index for r in kept] == list(range(len(kept)))
    assert len(kept) == (1 if case == "bag over its quota" else 0)
    fault_log.record(
        "06_disk_full_" + ("quota" if case == "bag over its quota" else "write_error"),
        "disk full: " + ("bag over max_bag_bytes after trial 0" if case == "bag over its quota"
                         else "every write beyond 60 kB of a file fails (RLIMIT_FSIZE, EFBIG)"),
        "recorder: free space / bag size at every split and each second; any write error",
        "recorder stops (one line, exit 4); trial manager aborts its trial (recorder gone)",
        None, f"bag opens; {len(kept)} completed trial(s) listed, no unfinished split left")


def test_trial_manager_killed_between_trials_leaves_zero_torque_and_every_trial(tmp_path):
    """A test-side learner sends the input of trial 0 only, so the trial manager is surely between
    trials (waiting for trial 1's) when it is killed; the arm holds the last sample's torque."""
    bag_dir = tmp_path / "bag"
    with NodeProcesses(tmp_path) as nodes, Probe("fault_probe") as probe, \
            Probe("fake_learner") as learner:
        commands = Commands(probe)
        references = learner.record(JointTrajectory, topics.REFERENCE, topics.LATCHED_QOS)
        learner.record(TrialResult, topics.TRIAL_RESULT, topics.RESULT_QOS)
        input_pub = learner.publisher(InputTrajectory, topics.INPUT_TRAJECTORY, topics.LATCHED_QOS)
        nodes.start_node("recorder", "aimole_ros.recorder_node", bag_dir=str(bag_dir))
        nodes.start_node("scara_sim", "sim_scara.scara_sim_node")
        nodes.start_node("watchdog", "aimole_ros.watchdog_node")
        manager = nodes.start_node("trial_manager", "aimole_ros.trial_manager_node",
                                   references=["workspace_sweep"], trials_per_reference=3,
                                   duration=0.5, recorder_node="recorder", watchdog_node="watchdog",
                                   learner_node="fake_learner")
        assert learner.spin_until(lambda: references, 60.0), nodes.log("trial_manager")
        # the probe hears the trial manager's and the watchdog's commands from the first
        assert probe.spin_until(lambda: commands.subscription.get_publisher_count() >= 2, 30.0)
        # non-zero to the last sample, and the last one told apart from the others: the probe
        # may miss the first commands (a reader can be matched before the writer knows of it)
        last = [0.05, 0.02]
        torques = np.column_stack([np.linspace(0.01, last[0], 50), np.full(50, last[1])])
        input_pub.publish(input_trajectory_to_msg(InputTrajectoryData(
            0, references[0].header.frame_id, ("joint1", "joint2"), 0.01, torques, "test", 0)))
        # trial 0 recorded (its split closed): the trial manager now waits for trial 1's input
        assert _spin_all((probe, learner), lambda: _recorded(bag_dir, topics.TRIAL_RESULT) == 1,
                         60.0), nodes.log("trial_manager")
        assert _spin_all((probe, learner), lambda: any(data == last for _, data in commands.received),
                         10.0), commands.received
        assert commands.received[-1][1] == last  # what the arm holds
        killed_at = time.monotonic()
        manager.send_signal(signal.SIGKILL)
        assert manager.wait(timeout=10.0) == -signal.SIGKILL
        assert probe.spin_until(lambda: commands.first_zero_after(killed_at) is not None, 10.0), \
            nodes.log("watchdog")
        time_to_zero = commands.first_zero_after(killed_at) - killed_at
        # logged once the readers (the recorder too) acknowledged the zero
        assert probe.spin_until(lambda: "watchdog commanded zero torque" in nodes.log("watchdog"), 10.0)
        nodes.processes["recorder"].send_signal(signal.SIGINT)
        assert nodes.wait("recorder", 30.0) == 0
    assert commands.received[-1][1] == [0.0, 0.0]
    assert "ABORTED" not in nodes.log("watchdog")  # no trial was cut, none is made up
    bag = _bag_dir(bag_dir)
    assert [(r.trial_index, r.aborted) for r in bag[topics.TRIAL_RESULT]] == [(0, False)]
    assert list(bag[topics.EFFORT_COMMANDS][-1].data) == [0.0, 0.0]
    fault_log.record(
        "08_trial_manager_killed_between", "trial manager SIGKILLed between trials (lockstep)",
        "watchdog: liveliness of the command publisher lost",
        "watchdog publishes zero torque (the arm held the last sample's); no trial record invented",
        round(time_to_zero, 3), "bag opens; the completed trial 0")


def test_arm_beyond_its_joint_range_at_trial_start_gets_no_torque(tmp_path):
    bag_dir = tmp_path / "bag"
    with NodeProcesses(tmp_path) as nodes:
        nodes.start_node("recorder", "aimole_ros.recorder_node", bag_dir=str(bag_dir))
        nodes.start_node("scara_sim", "sim_scara.scara_sim_node", initial_pose=[2.25, 0.0])
        nodes.start_node("learner", "aimole_ros.learner_node", trials_per_reference=3)
        nodes.start_node("trial_manager", "aimole_ros.trial_manager_node",
                         references=["workspace_sweep"], trials_per_reference=3, duration=0.5,
                         recorder_node="recorder")
        assert nodes.wait("trial_manager", 90.0) == 1, nodes.log("trial_manager")
        log = nodes.log("trial_manager")
        nodes.processes["recorder"].send_signal(signal.SIGINT)
        assert nodes.wait("recorder", 30.0) == 0
    assert "ABORTED: joint1 at 2.2500 rad left its range" in log and "at sample 0" in log
    bag = _bag_dir(bag_dir)  # the recorder was matched before the trial: it has every command
    commands = [list(c.data) for c in bag[topics.EFFORT_COMMANDS]]
    assert commands and all(data == [0.0, 0.0] for data in commands)
    results = bag[topics.TRIAL_RESULT]
    assert len(results) == 1 and results[0].aborted and "at sample 0" in results[0].abort_reason
    fault_log.record(
        "09_joint_limit_at_start", "arm outside its allowed joint range when the trial starts",
        "trial manager: range check of the initial state (sample 0)",
        "trial aborted before the first command; trial manager exit 1",
        None, "bag opens; the aborted trial 0 with its reason")


def test_a_non_finite_joint_state_mid_trial_aborts_at_zero_torque(tmp_path):
    """A driver that reports NaN positions (here a second node answering each of the arm's
    states with a NaN copy, stamped just after it): the tick that samples it aborts the trial."""
    bag_dir = tmp_path / "bag"
    with NodeProcesses(tmp_path) as nodes, Probe("fault_probe") as probe, Probe("nan_driver") as driver:
        commands = Commands(probe)
        _start_realtime_rig(nodes, bag_dir)
        assert probe.spin_until(lambda: commands.nonzero_run() >= 30, 120.0), nodes.log("trial_manager")
        nan_states = driver.publisher(JointState, topics.JOINT_STATES, topics.STREAM_QOS)
        sent: list[float] = []

        def spoil(msg: JointState) -> None:
            if msg.position and all(np.isfinite(msg.position)) and nan_states.get_subscription_count():
                msg.header.stamp.nanosec = min(msg.header.stamp.nanosec + 1, 999_999_999)
                msg.position = [float("nan")] * len(msg.position)
                nan_states.publish(msg)
                sent.append(time.monotonic())

        driver.node.create_subscription(JointState, topics.JOINT_STATES, spoil, topics.STREAM_QOS)
        assert _spin_all((probe, driver), lambda: sent and commands.first_zero_after(sent[0]) is not None,
                         60.0), nodes.log("trial_manager")
        assert nodes.wait("trial_manager", 30.0) == 1, nodes.log("trial_manager")
        time_to_zero = commands.first_zero_after(sent[0]) - sent[0]
        log = nodes.log("trial_manager")
        assert "ABORTED: non-finite joint state" in log and "zero torque commanded" in log, log
        nodes.processes["recorder"].send_signal(signal.SIGINT)
        assert nodes.wait("recorder", 30.0) == 0
    assert commands.received[-1][1] == [0.0, 0.0]
    bag = _bag_dir(bag_dir)
    assert list(bag[topics.EFFORT_COMMANDS][-1].data) == [0.0, 0.0]
    results = bag[topics.TRIAL_RESULT]
    assert results[-1].aborted and results[-1].abort_reason.startswith("non-finite joint state")
    assert not any(r.aborted for r in results[:-1])
    assert all(np.isfinite(r.states).all() for r in results)  # padded with the last finite state
    fault_log.record(
        "10_non_finite_state", "joint states with NaN positions mid-trial (realtime)",
        "trial manager: safety check of every sampled state",
        "zero torque, trial aborted (non-finite joint state); trial manager exit 1",
        round(time_to_zero, 3),
        f"bag opens; {len(results) - 1} completed trials and the aborted one, its states finite")


def _lockstep_rig_past_trial_0(nodes: NodeProcesses, probe: Probe, commands: Commands,
                               bag_dir: Path, planned: int, recorder_parameters: dict,
                               manager_parameters: dict) -> tuple:
    """Recorder, simulator, learner and a lockstep trial manager on workspace_sweep for
    ``planned`` trials, returned once trial 0 is in a closed split of the bag (the recorder's
    checkpoint) and 30 commands of a later trial reached the probe: a fault injected then lands
    mid-trial. Returns the recorder's and the simulator's processes."""
    recorder = nodes.start_node("recorder", "aimole_ros.recorder_node", bag_dir=str(bag_dir),
                                **recorder_parameters)
    simulator = nodes.start_node("scara_sim", "sim_scara.scara_sim_node")
    nodes.start_node("learner", "aimole_ros.learner_node", trials_per_reference=planned)
    nodes.start_node("trial_manager", "aimole_ros.trial_manager_node",
                     references=["workspace_sweep"], trials_per_reference=planned,
                     duration=2.0, recorder_node="recorder", **manager_parameters)
    assert probe.spin_until(lambda: _recorded(bag_dir, topics.TRIAL_RESULT) >= 1, 180.0), \
        nodes.log("recorder")
    after_trial_0 = len(commands.received)
    assert probe.spin_until(lambda: len(commands.received) >= after_trial_0 + 30, 60.0), \
        nodes.log("trial_manager")
    return recorder, simulator


def test_recorder_killed_while_it_checkpoints_keeps_every_closed_split(tmp_path):
    """The recorder closes a split every 50 ms (split_period), so a SIGKILL mid-trial lands in or
    next to a checkpoint; its heartbeat's liveliness lease runs out and the trial manager aborts
    the trial nobody records (the running one, or the next while the learner computes its
    input, if the running one ended within the lease).

    The run plans more trials than the kill ever lets it reach: lockstep trials are short, and
    with only a few planned, all of them could end while this (loaded) test process is still
    seeing trial 0 reach the bag, leaving no trial to kill the recorder in."""
    bag_dir = tmp_path / "bag"
    planned = 12
    with NodeProcesses(tmp_path) as nodes, Probe("fault_probe") as probe:
        commands = Commands(probe)
        results = probe.record(TrialResult, topics.TRIAL_RESULT, topics.RESULT_QOS)
        recorder, _ = _lockstep_rig_past_trial_0(nodes, probe, commands, bag_dir, planned,
                                                 {"split_period": 0.05}, {})
        killed_at = time.monotonic()
        recorder.send_signal(signal.SIGKILL)
        assert recorder.wait(timeout=10.0) == -signal.SIGKILL
        assert probe.spin_until(lambda: commands.first_zero_after(killed_at) is not None, 30.0)
        time_to_zero = commands.first_zero_after(killed_at) - killed_at
        assert nodes.wait("trial_manager", 30.0) == 1, nodes.log("trial_manager")
        assert probe.spin_until(lambda: results[-1].aborted, 10.0)
        log = nodes.log("trial_manager")
    assert "ABORTED: recorder gone" in log and "zero torque commanded" in log, log
    assert "recorder gone" in results[-1].abort_reason
    assert commands.received[-1][1] == [0.0, 0.0]
    assert Bag(bag_dir).message_count > 0  # killed in a split or between two, it opens
    assert not (bag_dir / "metadata.yaml.tmp").exists()
    kept = _bag_dir(bag_dir)[topics.TRIAL_RESULT]  # rosbags opens what metadata.yaml lists
    assert [r.trial_index for r in kept] == list(range(len(kept))) and 1 <= len(kept) < planned
    assert not any(r.aborted for r in kept)
    fault_log.record(
        "11_recorder_killed_at_checkpoint", "recorder SIGKILLed mid-trial (lockstep) while splitting every 50 ms",
        f"trial manager: the recorder's heartbeat lost its liveliness (lease {topics.RECORDER_LEASE_S} s)",
        "zero torque, the unrecorded trial aborted (recorder gone); trial manager exit 1",
        round(time_to_zero, 3),
        f"bag opens; the {len(kept)} trial(s) completed before the kill")


def test_recorder_killed_while_the_arm_is_silent_aborts_naming_the_recorder(tmp_path):
    """The simulator frozen (SIGSTOP) mid-trial in lockstep, then the recorder killed: the trial
    manager, waiting for the joint state that answers its command, aborts once the recorder's
    liveliness lease runs out and names the recorder, not ``robot_timeout`` later as a silent
    robot (joint states once stopped for 2 s after a recorder's kill in CI, why is not known),
    and the operator must see the first cause. ``robot_timeout`` is far longer than the lease, so
    only the recorder's loss can end the trial within the test's wait."""
    bag_dir = tmp_path / "bag"
    planned, robot_timeout = 12, 200.0
    with NodeProcesses(tmp_path) as nodes, Probe("fault_probe") as probe:
        commands = Commands(probe)
        results = probe.record(TrialResult, topics.TRIAL_RESULT, topics.RESULT_QOS)
        recorder, simulator = _lockstep_rig_past_trial_0(nodes, probe, commands, bag_dir, planned, {},
                                                         {"robot_timeout": robot_timeout})
        simulator.send_signal(signal.SIGSTOP)
        try:
            killed_at = time.monotonic()
            recorder.send_signal(signal.SIGKILL)
            assert recorder.wait(timeout=10.0) == -signal.SIGKILL
            assert probe.spin_until(lambda: commands.first_zero_after(killed_at) is not None, 30.0), \
                nodes.log("trial_manager")
            code = nodes.wait("trial_manager", 30.0)
        finally:
            simulator.send_signal(signal.SIGCONT)
        time_to_zero = commands.first_zero_after(killed_at) - killed_at
        assert probe.spin_until(lambda: results[-1].aborted, 10.0)
        log = nodes.log("trial_manager")
    assert code == 1, log
    assert "ABORTED: recorder gone" in log and "zero torque commanded" in log, log
    assert "recorder gone" in results[-1].abort_reason and "robot silent" not in log
    assert commands.received[-1][1] == [0.0, 0.0]
    kept = _bag_dir(bag_dir)[topics.TRIAL_RESULT]
    assert [r.trial_index for r in kept] == list(range(len(kept))) and 1 <= len(kept) < planned
    assert not any(r.aborted for r in kept)
    fault_log.record(
        "12_recorder_killed_robot_silent", "simulator frozen (SIGSTOP) mid-trial (lockstep), then the recorder SIGKILLed",
        f"trial manager, waiting for the joint state: the recorder's heartbeat lost its liveliness (lease {topics.RECORDER_LEASE_S} s)",
        f"zero torque, trial aborted (recorder gone, not robot silent: robot_timeout {robot_timeout:.0f} s); trial manager exit 1",
        round(time_to_zero, 3), f"bag opens; the {len(kept)} trial(s) completed before the kill")
