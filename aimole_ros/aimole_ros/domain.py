"""One experiment per ROS domain: find another experiment's nodes before starting ours.

Two experiments in one domain would drive each other's arm and mix each other's bags. Before
``aimole experiment`` starts a node it looks at the graph for nodes with the names of an
experiment's nodes (the graph needs a moment to show nodes that are already running, and a killed
node stays on it until DDS's participant lease, about 20 s, runs out). A running experiment's
recorder asserts its liveliness on :data:`~aimole_ros.topics.RECORDER_ALIVE`: once it has been
alive for longer than its lease, the nodes on the graph are live, not a killed process's ghosts,
and the refusal need not wait for them to leave.
"""

from __future__ import annotations

import time
from typing import Callable, Iterable

from rclpy.event_handler import QoSLivelinessChangedInfo, SubscriptionEventCallbacks
from rclpy.executors import Executor
from rclpy.node import Node
from std_msgs.msg import Empty

from aimole_ros import topics
from aimole_ros.guard import node_path


class OtherExperiment(Exception):
    """Another experiment's nodes are on the graph; the message names them."""


def experiment_nodes(graph: Iterable[tuple[str, str]], names: Iterable[str]) -> list[str]:
    """Nodes of the graph that carry one of an experiment's node names.

    Parameters
    ----------
    graph : iterable of (name, namespace)
        Every node on the graph.
    names : iterable of str
        The experiment's node names.

    Returns
    -------
    list of str
        Their fully qualified names, sorted.
    """
    names = set(names)
    return sorted({node_path(name, namespace) for name, namespace in graph if name in names})


def refuse_if_other_experiment(node: Node, executor: Executor, names: Iterable[str],
                               discovery_s: float, ghost_s: float,
                               stop: Callable[[], bool] = lambda: False) -> None:
    """Raise :class:`OtherExperiment` if an experiment's nodes are on the graph.

    The graph is watched for ``discovery_s``; nodes seen are given up to ``ghost_s`` to leave it,
    because a killed process stays on the graph until DDS's participant lease runs out, unless a
    recorder's heartbeat stays alive for two of its leases meanwhile: then they are live and the
    refusal is immediate.

    Parameters
    ----------
    node : rclpy.node.Node
        A node of ours in the domain (it spins meanwhile).
    executor : rclpy.executors.Executor
        The executor ``node`` is added to.
    names : iterable of str
        The experiment's node names.
    discovery_s : float
        How long to look when nothing shows up [s].
    ghost_s : float
        How long nodes that showed up may take to leave [s].
    stop : callable
        Ends the look early when it returns true (e.g. an interrupt).
    """
    names = list(names)
    started = time.monotonic()
    alive_since: list[float | None] = [None]  # when the recorder heartbeat was last seen come alive

    def on_liveliness(info: QoSLivelinessChangedInfo) -> None:
        alive_since[0] = (alive_since[0] or time.monotonic()) if info.alive_count > 0 else None

    # a ghost's writer may count as alive from the match until its lease runs out, never longer
    proven_alive_s = 2.0 * topics.RECORDER_LEASE_S
    heartbeat = node.create_subscription(
        Empty, topics.RECORDER_ALIVE, lambda _: None, topics.RECORDER_ALIVE_QOS,
        event_callbacks=SubscriptionEventCallbacks(liveliness=on_liveliness))
    found: list[str] = []
    try:
        while not stop():
            found = experiment_nodes(node.get_node_names_and_namespaces(), names)
            now = time.monotonic()
            live = alive_since[0] is not None and now - alive_since[0] >= proven_alive_s
            waited = now - started
            if (not found and waited >= discovery_s) or (found and live) or waited >= ghost_s:
                break
            executor.spin_once(timeout_sec=0.1)
    finally:
        node.destroy_subscription(heartbeat)
    if found and not stop():
        raise OtherExperiment(f"another experiment runs in ROS domain {node.context.get_domain_id()} "
                              f"({', '.join(found)} on the graph): set another ROS_DOMAIN_ID")
