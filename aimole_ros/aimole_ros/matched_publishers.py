"""Which publishers a subscription is matched with, by name, as a node can tell others.

DDS tells a node of the death of a publisher, or gives it a publisher's messages, only once its
subscription is matched with that publisher, and discovery matches each pair of endpoints in its
own time (seconds, on a loaded machine). The watchdog and the recorder therefore publish, latched,
a report of the publishers they are matched with, and the trial manager streams no trial before
the reports list the publishers that matter (:mod:`aimole_ros.peers`).

rclpy gives a subscription's matched *count* only, and the graph the publishers' names (endpoint
GIDs); the two are discovered separately. :func:`matched_publishers` therefore adds a publisher
the graph shows only once the count covers every publisher on the topic that the subscription's
QoS can match. A report is one ``<topic> <endpoint id>`` line per publisher (:func:`report_text`,
:func:`lists`); :class:`MatchedReport` publishes one for a node's subscriptions.
"""

from __future__ import annotations

from typing import Iterable, Mapping, Sequence

from rclpy.node import Node
from rclpy.qos import QoSCompatibility, QoSProfile, qos_check_compatible
from rclpy.subscription import Subscription
from std_msgs.msg import String

from aimole_ros import topics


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


def lists_every(report: str, publishers: Mapping[str, Sequence[str]]) -> bool:
    """True if a report lists every publisher given, and each topic given has one at least.

    A topic whose publishers the asking node's graph does not show yet counts as not listed:
    the graph is discovered apart from the matching, so an empty list says nothing.

    Parameters
    ----------
    report : str
        A :func:`report_text`.
    publishers : mapping of str to sequence of str
        Per topic, the :func:`endpoint_id` of each publisher that must be listed.

    Returns
    -------
    bool
    """
    return all(endpoints and all(lists(report, topic, endpoint) for endpoint in endpoints)
               for topic, endpoints in publishers.items())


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


class MatchedReport:
    """Publishes, latched on ``report_topic``, the publishers some subscriptions of a node are
    matched with, each time that changes (:func:`matched_publishers`, :func:`report_text`).

    Parameters
    ----------
    node : rclpy.node.Node
        The subscribing node; the report's publisher is created on it.
    report_topic : str
        Where the report goes (``std_msgs/msg/String``, :data:`aimole_ros.topics.LATCHED_QOS`).
    subscriptions : mapping of str to (Subscription, QoSProfile)
        Per topic, the subscription and the QoS it was created with.

    Attributes
    ----------
    matched : dict of str to set of str
        Per topic, the endpoint ids of the last :meth:`update`.
    """

    def __init__(self, node: Node, report_topic: str,
                 subscriptions: Mapping[str, tuple[Subscription, QoSProfile]]) -> None:
        self._node = node
        self._subscriptions = dict(subscriptions)
        self.matched: dict[str, set[str]] = {topic: set() for topic in self._subscriptions}
        self._published: str | None = None
        self._publisher = node.create_publisher(String, report_topic, topics.LATCHED_QOS)

    def update(self) -> bool:
        """Read the graph and publish the report if it changed.

        Returns
        -------
        bool
            True if a changed report was published.
        """
        for topic, (subscription, qos) in self._subscriptions.items():
            self.matched[topic] = matched_publishers(self._node, topic, qos,
                                                     subscription.get_publisher_count(),
                                                     self.matched[topic])
        report = report_text((topic, endpoint) for topic, endpoints in self.matched.items()
                             for endpoint in endpoints)
        if report == self._published:
            return False
        self._published = report
        self._publisher.publish(String(data=report))
        return True
