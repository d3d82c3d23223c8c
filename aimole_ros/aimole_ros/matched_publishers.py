"""Which publishers a subscription is matched with, by name, as a node can tell others.

DDS tells a node of the death of a publisher, or gives it a publisher's messages, only once its
subscription is matched with that publisher, and discovery matches each pair of endpoints in its
own time (seconds, on a loaded machine). The watchdog and the recorder therefore publish, latched,
a report of the publishers they are matched with, and the trial manager streams no trial before
the reports list the publishers that matter (:mod:`aimole_ros.trial_execution`).

rclpy gives a subscription's matched *count* only, and the graph the publishers' names (endpoint
GIDs); the two are discovered separately. :func:`matched_publishers` therefore adds a publisher
the graph shows only once the count covers every publisher on the topic that the subscription's
QoS can match. A report is one ``<topic> <endpoint id>`` line per publisher (:func:`report_text`,
:func:`lists`).
"""

from __future__ import annotations

from typing import Iterable, Sequence

from rclpy.node import Node
from rclpy.qos import QoSCompatibility, QoSProfile, qos_check_compatible


def endpoint_id(gid: Sequence[int]) -> str:
    """Text form of a DDS endpoint's GID, as the graph gives it (``TopicEndpointInfo.endpoint_gid``).

    Parameters
    ----------
    gid : sequence of int
        The GID's bytes.

    Returns
    -------
    str
        The bytes in hexadecimal, joined by dots (as rclpy prints a GID).
    """
    return ".".join(f"{byte:02x}" for byte in gid)


def report_text(entries: Iterable[tuple[str, str]]) -> str:
    """A report of matched publishers.

    Parameters
    ----------
    entries : iterable of (str, str)
        ``(topic, endpoint id)`` of each publisher.

    Returns
    -------
    str
        One ``<topic> <endpoint id>`` line each, sorted, without repeats (empty: none).
    """
    return "\n".join(sorted({f"{topic} {endpoint}" for topic, endpoint in entries}))


def lists(report: str, topic: str, endpoint: str) -> bool:
    """True if a report lists a publisher of ``topic``.

    Parameters
    ----------
    report : str
        A :func:`report_text`.
    topic : str
    endpoint : str
        The publisher's :func:`endpoint_id`.

    Returns
    -------
    bool
    """
    return bool(endpoint) and f"{topic} {endpoint}" in report.splitlines()


def node_publishers(node: Node, topic: str, name: str, namespace: str = "/") -> list[str]:
    """Endpoint ids of the publishers of node ``name`` on ``topic``, as ``node``'s graph shows them.

    Parameters
    ----------
    node : rclpy.node.Node
        The node whose graph is read.
    topic : str
    name, namespace : str
        The publishing node.

    Returns
    -------
    list of str
    """
    return [endpoint_id(info.endpoint_gid) for info in node.get_publishers_info_by_topic(topic)
            if (info.node_name, info.node_namespace) == (name.lstrip("/"), namespace)]


def matched_publishers(node: Node, topic: str, qos: QoSProfile, matched_count: int,
                       previous: Iterable[str]) -> set[str]:
    """Endpoint ids of the publishers of other nodes a subscription of ``node`` is matched with.

    Parameters
    ----------
    node : rclpy.node.Node
        The subscribing node (its own publishers on the topic are matched but not listed).
    topic : str
    qos : rclpy.qos.QoSProfile
        The subscription's QoS: a publisher whose offer it cannot match is left out.
    matched_count : int
        The subscription's ``get_publisher_count()``.
    previous : iterable of str
        What the last call returned.

    Returns
    -------
    set of str
        The compatible publishers of other nodes on the graph if ``matched_count`` covers every
        compatible publisher (this node's own included); otherwise those of ``previous`` still on
        the graph (a publisher the graph shows first is added once DDS has matched it).
    """
    own = (node.get_name(), node.get_namespace())
    compatible = [info for info in node.get_publishers_info_by_topic(topic)
                  if qos_check_compatible(info.qos_profile, qos)[0] != QoSCompatibility.ERROR]
    others = {endpoint_id(info.endpoint_gid) for info in compatible
              if (info.node_name, info.node_namespace) != own}
    if matched_count < len(compatible):
        others &= set(previous)
    return others
