"""ROS 2 side of AI-MOLE: learner and trial-manager nodes, recorder, replay and the ``aimole`` CLI."""
