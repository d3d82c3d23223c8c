"""The nodes a trial depends on, as the trial manager watches them.

:class:`PeerChecks` is the part of :class:`aimole_ros.trial_manager_node.TrialManagerNode` that
knows its peers: whether the arm, the learner, the recorder and the watchdog are matched before
the first trial (:meth:`PeerChecks.wait_for_peers`, logging what it waits for); the recorder's
heartbeat (its liveliness, :data:`aimole_ros.topics.RECORDER_ALIVE`) and its report of the
publishers it records (:data:`aimole_ros.topics.RECORDER_MATCHED`); the watchdog's report of
its watch (:data:`aimole_ros.topics.WATCHDOG_WATCHING`) and its notices of a zero it commanded
in a trial (:data:`aimole_ros.topics.WATCHDOG_ZEROED`, :mod:`aimole_ros.watchdog`); and
intruders, publishers on the command topic other than this node and ``command_peers``
(:mod:`aimole_ros.guard`). A trial that one of them ends raises :class:`TrialAborted` with the
reason (:mod:`aimole_ros.trial_execution` handles it).
"""

from __future__ import annotations

import time
from typing import Callable

from rclpy.event_handler import QoSLivelinessChangedInfo
from rclpy.subscription import Subscription
from std_msgs.msg import String

from aimole_ros import topics
from aimole_ros.guard import foreign_nodes, intruder_reason
from aimole_ros.matched_publishers import lists_every, node_publishers
from aimole_ros.motion_server import TrialAborted
from aimole_ros.watchdog import ZEROED_REASON, parse_zero_notice

#: How often :meth:`PeerChecks.wait_for_peers` logs what it still waits for [s].
PEER_WAIT_LOG_S = 10.0


class IntruderAborted(TrialAborted):
    """A trial ended because another node publishes on the command topic."""


class PeerChecks:
    """The trial manager's watch of its peers; see the module docstring.

    A mixin of :class:`~aimole_ros.trial_manager_node.TrialManagerNode` (through
    :class:`~aimole_ros.trial_execution.TrialExecution`), which sets up what it uses: the
    parameters (``_timing``, ``_robot_timeout``, ``_recorder_node``, ``_learner_node``,
    ``_watchdog_node``, ``_command_peers``, ``startup_timeout``), the publishers, subscriptions
    and the reset client of its ``on_configure``, ``_last_state_at``, the recorder's liveliness
    count (``_recorder_alive``) and the latest reports (``_reports``).
    """

    def _intruders(self) -> list[str]:
        return foreign_nodes([(p.node_name, p.node_namespace) for p in
                              self.get_publishers_info_by_topic(topics.EFFORT_COMMANDS)],
                             self._command_peers)

    def _raise_if_intruder(self) -> None:
        intruders = self._intruders()
        if intruders:
            raise IntruderAborted(intruder_reason(topics.EFFORT_COMMANDS, intruders))

    def _hold_zero_against_intruders(self) -> None:
        """Keep commanding zero at the sample rate while an intruder is on the graph, at most
        ``robot_timeout``: the arm holds the last command it got, and that must be ours."""
        deadline = time.monotonic() + self._robot_timeout
        while self._intruders() and time.monotonic() < deadline:
            self.command_zero()
            self.spin_for(self.sample_time)

    def _watch_watchdog_zeroes(self) -> Subscription | None:
        """The watchdog's notices of its zeros (:mod:`aimole_ros.watchdog`), if it has one."""
        self._zeroed_trials: set[tuple[str, int]] = set()
        return self.create_subscription(String, topics.WATCHDOG_ZEROED, self._on_watchdog_zeroed,
                                        topics.RESULT_QOS) if self._watchdog_node else None

    def _on_watchdog_zeroed(self, msg: String) -> None:
        self._zeroed_trials.add(parse_zero_notice(msg.data))  # None for other text: never matches

    def _raise_if_zeroed(self, trial_index: int) -> None:
        if (self._reference.name, trial_index) in self._zeroed_trials:
            raise TrialAborted(ZEROED_REASON)

    def _on_recorder_liveliness(self, info: QoSLivelinessChangedInfo) -> None:
        self._recorder_alive = info.alive_count

    def _recorder_gone(self) -> bool:
        return bool(self._recorder_node) and self._recorder_alive == 0

    def _raise_if_recorder_gone(self) -> None:
        if self._recorder_gone():
            raise TrialAborted(f"recorder gone: {self._recorder_node!r} stopped asserting its "
                               f"liveliness on {topics.RECORDER_ALIVE} (killed, or see its log)")

    def _recorder_missing(self) -> str | None:
        """What keeps the recorder from being ready, or None once it is alive, subscribes to
        every topic of the experiment and reports its subscriptions matched with every
        publisher of this node and of the learner node on them
        (:data:`aimole_ros.topics.RECORDER_MATCHED`), among them at least this node's
        reference, command and result publishers and the learner's input one."""
        if self._recorder_alive == 0:
            return f"no live heartbeat on {topics.RECORDER_ALIVE}"
        recorder = self._recorder_node.lstrip("/")
        for topic in topics.EXPERIMENT_TOPICS:
            nodes = {info.node_name for info in self.get_subscriptions_info_by_topic(topic)}
            if recorder not in nodes:
                return f"no subscription to {topic} on the graph"
        if recorder not in {info.node_name for info in
                            self.get_publishers_info_by_topic(topics.RECORDER_MATCHED)}:
            return f"no publisher of {topics.RECORDER_MATCHED} on the graph"
        namespace = self.get_namespace()
        # What a trial cannot be replayed without must be listed even before this node's graph
        # shows it (an empty list proves nothing): its own publishers and the learner's inputs.
        required = {topic: node_publishers(self, topic, self.get_name(), namespace)
                    for topic in (topics.REFERENCE, topics.EFFORT_COMMANDS, topics.TRIAL_RESULT)}
        required[topics.INPUT_TRAJECTORY] = node_publishers(self, topics.INPUT_TRAJECTORY,
                                                            self._learner_node, namespace)
        shown = {topic: node_publishers(self, topic, self._learner_node, namespace)
                 for topic in (topics.PROGRESS, topics.LEARNER_CONFIG)}
        required.update({topic: endpoints for topic, endpoints in shown.items() if endpoints})
        report = self._reports[topics.RECORDER_MATCHED]
        unlisted = sorted(topic for topic, endpoints in required.items()
                          if not lists_every(report, {topic: endpoints}))
        if unlisted:
            return (f"its report on {topics.RECORDER_MATCHED} does not list the publishers "
                    f"on {', '.join(unlisted)}")
        return None

    def _recorder_subscribed(self) -> bool:
        """True once the recorder is ready (:meth:`_recorder_missing` finds nothing missing)."""
        return self._recorder_missing() is None

    def _watchdog_watching(self) -> bool:
        """True while the watchdog node publishes a report that lists this node's command
        publisher: the watchdog's liveliness watch is matched with it."""
        name = self._watchdog_node.lstrip("/")
        if name not in {info.node_name for info in
                        self.get_publishers_info_by_topic(topics.WATCHDOG_WATCHING)}:
            return False
        mine = node_publishers(self, topics.EFFORT_COMMANDS, self.get_name(), self.get_namespace())
        return lists_every(self._reports[topics.WATCHDOG_WATCHING], {topics.EFFORT_COMMANDS: mine})

    def missing_peer(self) -> str | None:
        """What of arm, learner, recorder and watchdog is not matched now, or None."""
        realtime = self._timing == "realtime"  # states must arrive: a publisher may be a ghost
        checks: dict[str, Callable[[], bool]] = {
            "reset service": self._reset_client.service_is_ready,
            "joint state publisher": lambda: self._state_sub.get_publisher_count() > 0 and (
                not realtime or time.monotonic() - self._last_state_at <= self._robot_timeout),
            "command subscriber": lambda: self._command_pub.get_subscription_count() > 0,
            "learner (reference subscriber)": lambda: self._reference_pub.get_subscription_count() > 0,
            "learner (trial result subscriber)": lambda: self._result_pub.get_subscription_count() > 0,
            "learner (input trajectory publisher)": lambda: self._input_sub.get_publisher_count() > 0,
        }
        if self._recorder_node:
            # the recorder must be matched with the learner's inputs, found by the learner's name
            checks[f"learner node {self._learner_node!r} publishing {topics.INPUT_TRAJECTORY} "
                   "(parameter learner_node)"] = lambda: bool(node_publishers(
                       self, topics.INPUT_TRAJECTORY, self._learner_node, self.get_namespace()))
        missing = next((what for what, check in checks.items() if not check()), None)
        if missing is None and self._recorder_node:
            detail = self._recorder_missing()  # said, so that a slow rig's log tells what waits
            if detail is not None:
                missing = f"recorder node {self._recorder_node!r} ({detail})"
        if missing is None and self._watchdog_node and not self._watchdog_watching():
            missing = f"watchdog node {self._watchdog_node!r} watching the command publisher"
        return missing

    def wait_for_peers(self) -> str | None:
        """Wait up to ``startup_timeout`` until :meth:`missing_peer` finds nothing missing,
        logging what is still missing every :data:`PEER_WAIT_LOG_S` seconds (a slow rig's log
        tells what it waits for).

        Returns
        -------
        str or None
            None once everything is matched; else what was still missing at the timeout.
        """
        started = time.monotonic()
        last = {"missing": None, "logged": started}  # the graph read once per check

        def ready() -> bool:
            last["missing"] = missing = self.missing_peer()
            now = time.monotonic()
            if missing is not None and now - last["logged"] >= PEER_WAIT_LOG_S:
                last["logged"] = now
                self.get_logger().info(f"waiting for the {missing} ({now - started:.0f} s of "
                                       f"startup_timeout {self.startup_timeout} s)")
            return missing is None

        self.spin_until(ready, self.startup_timeout)
        return last["missing"]
