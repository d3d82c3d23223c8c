"""Who the trial manager trusts on the ROS graph (pure functions, no ROS).

The trial manager owns the command topic during an experiment and takes its inputs from one
learner. These checks decide, from what the ROS graph and the messages say:

* :func:`foreign_nodes` / :func:`intruder_reason`: a publisher on the command topic that is not
  the trial manager or the watchdog is an intruder; a trial with an intruder aborts, naming it;
* :func:`input_refusal`: an input trajectory is used only if it carries this experiment's id
  (``header.frame_id``, set by the learner from its ``experiment_id`` parameter) and is the one
  the trial manager waits for; anything else is ignored with a warning;
* :func:`other_experiment`: a second trial manager, or a second learner, on the graph means
  another experiment shares this ROS domain, and this one refuses to start.
"""

from __future__ import annotations

from typing import Iterable


#: The name the graph gives a publisher whose node it has not discovered yet (DDS announces
#: endpoints before the node information); it is checked again once the node is known.
UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"


def node_path(name: str, namespace: str) -> str:
    """Fully qualified node name, e.g. ``/learner`` or ``/rig2/learner``.

    Parameters
    ----------
    name, namespace : str
        As the graph reports them.

    Returns
    -------
    str
    """
    return namespace.rstrip("/") + "/" + name


def foreign_nodes(publishers: Iterable[tuple[str, str]], allowed: Iterable[str]) -> list[str]:
    """Publishers of a topic that are not among the allowed nodes.

    Parameters
    ----------
    publishers : iterable of (name, namespace)
        Nodes that publish on the topic (one entry per publisher).
    allowed : iterable of str
        Node names that may publish (without namespace: ``trial_manager``, ``watchdog``).

    Returns
    -------
    list of str
        Fully qualified names of the others, sorted, without repeats (publishers of a node not
        discovered yet are left for a later check).
    """
    allowed = set(allowed) | {UNKNOWN_NODE}
    return sorted({node_path(name, namespace) for name, namespace in publishers
                   if name not in allowed})


def intruder_reason(topic: str, intruders: list[str]) -> str:
    """Why a trial stops when another node publishes on the command topic.

    Parameters
    ----------
    topic : str
        The command topic.
    intruders : list of str
        Their node names (:func:`foreign_nodes`).

    Returns
    -------
    str
    """
    return (f"foreign publisher on {topic}: {', '.join(intruders)} (the trial manager owns the "
            "command topic during a trial; the arm may still receive that node's commands)")


def input_refusal(experiment_id: str, expected_id: str, key: tuple[str, int],
                  awaited: tuple[str, int] | None) -> str | None:
    """Why an input trajectory is ignored, or None to use it.

    Parameters
    ----------
    experiment_id : str
        The id the message carries (``header.frame_id``).
    expected_id : str
        This experiment's id; empty: not checked (nodes started by hand without one).
    key : (str, int)
        The message's reference name and trial index.
    awaited : (str, int) or None
        The trial the trial manager waits for an input for (None: none now).

    Returns
    -------
    str or None
    """
    if expected_id and experiment_id != expected_id:
        return (f"experiment id {experiment_id!r} is not this experiment's: not from its "
                "learner")
    if key != awaited:
        waiting = "no input" if awaited is None else f"{awaited[0]} trial {awaited[1]}"
        return f"for {key[0]} trial {key[1]} while waiting for {waiting} (out of sequence)"
    return None


def other_experiment(nodes: Iterable[tuple[str, str]], own: tuple[str, str], learner: str,
                     input_publishers: Iterable[tuple[str, str]]) -> str | None:
    """Why this experiment must not start because another one shares the domain, or None.

    Parameters
    ----------
    nodes : iterable of (name, namespace)
        Every node on the graph.
    own : (str, str)
        This trial manager's name and namespace.
    learner : str
        Name of the learner node it works with.
    input_publishers : iterable of (name, namespace)
        Publishers of the input trajectory topic.

    Returns
    -------
    str or None
    """
    same = sorted(node_path(*node) for node in nodes if node[0] == own[0])
    if len(same) > 1:
        return (f"another trial manager is on the graph ({', '.join(same)}): another "
                "experiment runs in this ROS domain; use another ROS_DOMAIN_ID")
    learners = [node_path(*p) for p in input_publishers if p[0] == learner]
    if len(learners) > 1:
        return (f"{len(learners)} learners publish input trajectories ({', '.join(sorted(learners))}):"
                " another experiment runs in this ROS domain; use another ROS_DOMAIN_ID")
    return None
