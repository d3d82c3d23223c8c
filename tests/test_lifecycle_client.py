"""LifecycleClient against a fake managed node whose answers can be held back.

A dropped service answer (the server's response writer not yet matched with the client's
reader) looks to the client like an answer that never comes. The fake node holds its first
``change_state`` answer until the test releases it, which the client cannot tell from a dropped
one: the client must then find out from ``get_state`` whether the transition happened, resend it
only if it did not, and still report a real refusal as one.
"""

from __future__ import annotations

import threading

import pytest
import rclpy
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor

from aimole_ros.lifecycle_client import GOAL_STATES, LifecycleClient, LifecycleError
from ros_harness import Probe

pytestmark = pytest.mark.timeout(120)

#: Transitions the fake allows, from each state.
ALLOWED = {"unconfigured": {Transition.TRANSITION_CONFIGURE},
           "inactive": {Transition.TRANSITION_ACTIVATE, Transition.TRANSITION_CLEANUP},
           "active": {Transition.TRANSITION_DEACTIVATE}}


class FakeManagedNode:
    """``/fake_managed/change_state`` and ``get_state`` in a context and threads of their own.

    With ``hold_first``, the first ``change_state`` request waits for :attr:`release` before it
    is answered; ``apply_held`` says whether it makes its transition before waiting (its answer
    was the part lost) or not (the request was).
    """

    def __init__(self, state: str, hold_first: bool = False, apply_held: bool = True) -> None:
        self.state, self.hold_first, self.apply_held = state, hold_first, apply_held
        self.requests: list[int] = []
        self.release, self.held_answered = threading.Event(), threading.Event()
        self.context = rclpy.Context()
        rclpy.init(args=[], context=self.context)
        self.node = rclpy.create_node("fake_managed", context=self.context)
        group = ReentrantCallbackGroup()
        self.node.create_service(ChangeState, "/fake_managed/change_state", self._change,
                                 callback_group=group)
        self.node.create_service(GetState, "/fake_managed/get_state", self._get, callback_group=group)
        self.executor = MultiThreadedExecutor(num_threads=4, context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _apply(self, transition: int) -> bool:
        if transition not in ALLOWED.get(self.state, set()):
            return False
        self.state = GOAL_STATES[transition]
        return True

    def _change(self, request, response):
        self.requests.append(request.transition.id)
        if self.hold_first and len(self.requests) == 1:
            response.success = self._apply(request.transition.id) if self.apply_held else False
            self.release.wait(60.0)  # bounded: the test releases it as soon as it is done
            self.held_answered.set()
            return response
        response.success = self._apply(request.transition.id)
        return response

    def _get(self, request, response):
        response.current_state = State(label=self.state)
        return response

    def close(self) -> None:
        self.release.set()
        if self.hold_first and self.requests:
            self.held_answered.wait(10.0)  # its answer is sent before the node goes
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture()
def probe():
    client_side = Probe("lifecycle_probe")
    yield client_side
    client_side.close()


def _client(probe: Probe, attempt_s: float) -> LifecycleClient:
    return LifecycleClient(probe.node, probe.spin_until, "fake_managed", attempt_s=attempt_s)


def test_a_transition_whose_answer_is_lost_is_not_sent_twice(probe):
    fake = FakeManagedNode("unconfigured", hold_first=True, apply_held=True)
    try:
        _client(probe, 0.5).transition(Transition.TRANSITION_CONFIGURE, 30.0)
        assert fake.state == "inactive"
        assert fake.requests == [Transition.TRANSITION_CONFIGURE]  # the state showed it was done
    finally:
        fake.close()


def test_a_lost_request_is_sent_again_until_the_node_makes_the_transition(probe):
    fake = FakeManagedNode("unconfigured", hold_first=True, apply_held=False)
    try:
        _client(probe, 0.5).transition(Transition.TRANSITION_CONFIGURE, 30.0)
        assert fake.state == "inactive"
        assert fake.requests == [Transition.TRANSITION_CONFIGURE] * 2
    finally:
        fake.close()


def test_a_refused_transition_is_reported_with_the_node_s_state(probe):
    fake = FakeManagedNode("active")
    try:
        client = _client(probe, 10.0)
        with pytest.raises(LifecycleError, match="refused lifecycle transition .* in state active"):
            client.transition(Transition.TRANSITION_CONFIGURE, 30.0)
        assert client.state(10.0) == "active"
        client.transition(Transition.TRANSITION_DEACTIVATE, 30.0)
        assert fake.state == "inactive"
    finally:
        fake.close()


def test_a_node_that_is_not_running_is_named(probe):
    with pytest.raises(LifecycleError, match="no lifecycle service /fake_managed/change_state"):
        _client(probe, 0.5).transition(Transition.TRANSITION_CONFIGURE, 0.5)
