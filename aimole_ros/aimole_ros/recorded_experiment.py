"""An AI-MOLE experiment as a bag recorded it: configuration, references, inputs, trials.

Everything is decoded with :mod:`aimole_ros.conversions`, the same checks the nodes apply, so a
message the learner would have rejected (wrong lengths, names, non-finite values) is listed in
:attr:`RecordedExperiment.rejected` instead of being used.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any, Sequence

from aimole_ros import topics
from aimole_ros.bag import Bag
from aimole_ros.conversions import (InputTrajectoryData, LearnerConfig, MessageError, Reference,
                                    TrialData, input_trajectory_from_msg, joint_state_names,
                                    learner_config_from_msg, reference_from_msg,
                                    trial_result_from_msg)


@dataclass
class ReferenceRecord:
    """What was recorded for one reference motion, in recording order.

    Attributes
    ----------
    name : str
        Reference name.
    reference : Reference or None
        The reference trajectory (None if it was not recorded).
    inputs : list of InputTrajectoryData
        Every input trajectory the learner published for it.
    trials : list of TrialData
        Every trial result (aborted ones included).
    progress : list
        The learner's ``aimole_msgs/LearningProgress`` messages.
    """

    name: str
    reference: Reference | None = None
    inputs: list[InputTrajectoryData] = field(default_factory=list)
    trials: list[TrialData] = field(default_factory=list)
    progress: list[Any] = field(default_factory=list)

    @property
    def completed_trials(self) -> list[TrialData]:
        """Trials that ran to the end (the ones learned from)."""
        return [trial for trial in self.trials if not trial.aborted]

    @property
    def mode(self) -> str:
        """Learner mode that produced the inputs ("" if none was recorded)."""
        for source in (self.inputs, self.progress):
            if source:
                return str(source[-1].mode)
        return ""


@dataclass
class RecordedExperiment:
    """The experiment content of a bag (see the module docstring).

    Attributes
    ----------
    config : LearnerConfig or None
        The learner's published configuration (mode, seed, input limits, joint names).
    references : dict of str to ReferenceRecord
        Per reference, in the order the references first appear in the bag.
    rejected : list of str
        One line per recorded message that failed validation.
    """

    config: LearnerConfig | None = None
    references: dict[str, ReferenceRecord] = field(default_factory=dict)
    rejected: list[str] = field(default_factory=list)

    @property
    def joint_names(self) -> tuple[str, ...] | None:
        """Joint (input and output) names of the learner, if its configuration was recorded."""
        return None if self.config is None else self.config.input_names

    def record(self, name: str) -> ReferenceRecord:
        """The record of a reference, created on first use."""
        return self.references.setdefault(name, ReferenceRecord(name))

    @classmethod
    def from_bag(cls, bag: Bag | str | os.PathLike[str]) -> "RecordedExperiment":
        """Decode a bag written by the recorder (or by :class:`~aimole_ros.bag.BagWriter`).

        Raises
        ------
        ValueError
            If the bag holds no AI-MOLE topic at all.
        """
        return cls.from_bags([bag])

    @classmethod
    def from_bags(cls, bags: Sequence[Bag | str | os.PathLike[str]]) -> "RecordedExperiment":
        """Decode the bags of one experiment recorded in parts, oldest first (a run and the runs
        that resumed it): each reference's trials and inputs follow on from part to part.

        Raises
        ------
        ValueError
            If there is no bag, a bag holds no AI-MOLE topic at all, or two parts were recorded
            with different learner configurations.
        """
        if not bags:
            raise ValueError("no bag to decode")
        experiment = cls()
        for bag in bags:
            bag = bag if isinstance(bag, Bag) else Bag(bag)
            before = experiment.config
            experiment._read(bag)
            if before is not None and experiment.config != before:
                raise ValueError(f"{bag.path} was recorded with learner configuration "
                                 f"{experiment.config}, the part before it with {before}")
        return experiment

    def _read(self, bag: Bag) -> None:
        wanted = (topics.LEARNER_CONFIG, topics.REFERENCE, topics.INPUT_TRAJECTORY,
                  topics.TRIAL_RESULT, topics.PROGRESS)
        if not set(wanted) & set(bag.topics):
            raise ValueError(f"{bag.path} holds none of the AI-MOLE topics {list(wanted)}")
        for raw, message in bag.messages(wanted):
            try:
                self._add(raw.topic, message)
            except MessageError as error:
                self.rejected.append(f"{raw.topic} at {raw.log_time_ns * 1e-9:.3f} s: {error}")

    def _add(self, topic: str, message: Any) -> None:
        names = self.joint_names
        if topic == topics.LEARNER_CONFIG:
            self.config = learner_config_from_msg(message)
        elif topic == topics.REFERENCE:
            reference = reference_from_msg(message, names)
            self.record(reference.name).reference = reference
        elif topic == topics.INPUT_TRAJECTORY:
            data = input_trajectory_from_msg(message, names,
                                             None if names is None else joint_state_names(names))
            self.record(data.reference_name).inputs.append(data)
        elif topic == topics.TRIAL_RESULT:
            trial = trial_result_from_msg(
                message, names, None if names is None else joint_state_names(names))
            self.record(trial.reference_name).trials.append(trial)
        elif topic == topics.PROGRESS:
            if not message.reference_name:
                raise MessageError("progress without a reference name")
            self.record(message.reference_name).progress.append(message)
