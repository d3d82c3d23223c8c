"""Lifecycle transitions of a managed node that survive a dropped service answer.

A ROS 2 service client is "ready" once the server's request reader is matched; its own response
reader may be matched with the server's response writer later. A request sent in between is
served, but the server drops the answer ("failed to send response (timeout)" in its log) and the
client waits forever. Lifecycle transitions are not idempotent (a repeated ``configure`` is
refused), so :class:`LifecycleClient` does not simply resend: after an attempt without an answer
it asks the node's state (``GetState`` changes nothing and is asked again freely) and resends the
transition only while the node is not yet in the transition's goal state.
"""

from __future__ import annotations

import time
from typing import Callable, Optional

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.node import Node

#: How long one request waits for its answer before the state is asked [s]: a transition of
#: the trial manager takes milliseconds, a dropped answer never comes.
ATTEMPT_S = 2.0
#: The state each transition ends in (lifecycle_msgs/msg/Transition ids).
GOAL_STATES = {
    Transition.TRANSITION_CONFIGURE: "inactive",
    Transition.TRANSITION_CLEANUP: "unconfigured",
    Transition.TRANSITION_ACTIVATE: "active",
    Transition.TRANSITION_DEACTIVATE: "inactive",
    Transition.TRANSITION_UNCONFIGURED_SHUTDOWN: "finalized",
    Transition.TRANSITION_INACTIVE_SHUTDOWN: "finalized",
    Transition.TRANSITION_ACTIVE_SHUTDOWN: "finalized",
}


class LifecycleError(RuntimeError):
    """A transition was refused, or the node did not answer in time."""


class LifecycleClient:
    """``change_state`` and ``get_state`` of one managed node (module notes).

    Parameters
    ----------
    node : rclpy.node.Node
        The node the clients live on.
    spin_until : callable
        ``spin_until(done, timeout) -> bool``: processes the node's callbacks until ``done()``
        or the timeout, returning ``done()`` (the caller's executor loop).
    managed_node : str
        Name of the managed node (``trial_manager``).
    attempt_s : float
        Wait for one answer (:data:`ATTEMPT_S`).
    """

    def __init__(self, node: Node, spin_until: Callable[[Callable[[], bool], float], bool],
                 managed_node: str, attempt_s: float = ATTEMPT_S) -> None:
        self._spin_until = spin_until
        self._attempt_s = float(attempt_s)
        self.managed_node = managed_node.strip("/")
        self._change = node.create_client(ChangeState, f"/{self.managed_node}/change_state")
        self._get = node.create_client(GetState, f"/{self.managed_node}/get_state")

    def _answer(self, client, request, timeout: float):
        """The response to one request, or None when none came within ``timeout``."""
        future = client.call_async(request)
        if self._spin_until(future.done, timeout):
            return future.result()
        client.remove_pending_request(future)
        return None

    def _ready(self, deadline: float) -> None:
        for client in (self._change, self._get):
            if not self._spin_until(client.service_is_ready, max(0.0, deadline - time.monotonic())):
                raise LifecycleError(f"no lifecycle service {client.srv_name} (is "
                                     f"{self.managed_node} running?)")

    def state(self, timeout: float) -> Optional[str]:
        """The node's lifecycle state label (``unconfigured``, ``inactive``, ``active``, ...).

        Parameters
        ----------
        timeout : float
            Longest wait [s]; the request is repeated every :attr:`attempt_s`.

        Returns
        -------
        str or None
            None if no answer came within ``timeout``.
        """
        deadline = time.monotonic() + timeout
        self._ready(deadline)
        while True:
            left = deadline - time.monotonic()
            if left <= 0.0:
                return None
            response = self._answer(self._get, GetState.Request(), min(self._attempt_s, left))
            if response is not None:
                return response.current_state.label

    def transition(self, transition_id: int, timeout: float) -> None:
        """Take the node through one transition, whatever becomes of the answers.

        Parameters
        ----------
        transition_id : int
            A ``lifecycle_msgs/msg/Transition`` id of :data:`GOAL_STATES`.
        timeout : float
            Longest wait for the node to reach the goal state [s].

        Raises
        ------
        LifecycleError
            If the node refuses the transition from a state other than its goal, or does not
            reach the goal state within ``timeout``.
        """
        goal = GOAL_STATES[transition_id]
        deadline = time.monotonic() + timeout
        self._ready(deadline)
        request = ChangeState.Request(transition=Transition(id=transition_id))
        while time.monotonic() < deadline:
            response = self._answer(self._change, request,
                                    min(self._attempt_s, max(0.0, deadline - time.monotonic())))
            if response is not None and response.success:
                return
            # no answer (dropped, or the request was), or refused: perhaps because an earlier
            # request of ours, whose answer was dropped, already made the transition
            label = self.state(min(self._attempt_s, max(0.0, deadline - time.monotonic())))
            if label == goal:
                return
            if response is not None and label is not None:
                raise LifecycleError(f"{self.managed_node} refused lifecycle transition "
                                     f"{transition_id} (to {goal}) in state {label}")
        raise LifecycleError(f"{self.managed_node} did not reach lifecycle state {goal} within "
                             f"{timeout:g} s")
