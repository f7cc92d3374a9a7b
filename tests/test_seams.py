"""A new learner, a new gesture classifier and a new hand driver: each one class plus one registry line
(issue 12). The classes here stand in for "one new file"; the registry lines are the ``setitem`` calls."""

import json
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any, ClassVar

import numpy as np
import pytest

from gripdrive.app import wiring
from gripdrive.app.cli import main
from gripdrive.clock import VirtualClock
from gripdrive.config import parse_settings
from gripdrive.control import ControlLoop
from gripdrive.devices.base import Capabilities, Command, Device, DeviceState
from gripdrive.learner import LEARNERS, load, make_learner, save
from gripdrive.sensing import Gesture
from gripdrive.sensing.registry import CLASSIFIERS, make_classifier
from gripdrive.task import Task, TaskSpec
from sim_devices.device import SimArmDevice
from sim_devices.hand import KinematicArm, SimHand
from sim_devices.user import SimulatedUser, UserProfile
from sim_devices.world import SimEpisodes, UserWatches


# ----- a learner: always the same grip, then straight to the object ---------------------------------------------
@dataclass(frozen=True)
class ConstantConfig:
    n_actions: int
    grip: int = 0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class ConstantGrip:
    kind: ClassVar[str] = "constant"

    @classmethod
    def config_from(cls, n_actions: int, options: Mapping[str, Any], seed: int) -> ConstantConfig:
        return ConstantConfig(n_actions)

    @classmethod
    def config_from_dict(cls, d: Mapping[str, Any]) -> ConstantConfig:
        return ConstantConfig(**d)

    @classmethod
    def restore(cls, config, header, arrays):
        learner = cls(config)
        learner.episodes = int(header["episodes"])
        return learner

    def __init__(self, config: ConstantConfig) -> None:
        self.config, self.nonfinite_q, self.episodes = config, 0, 0

    def _act(self, mask):
        toward_object = self.config.n_actions - 2
        if mask[self.config.grip] and not mask[toward_object]:
            return self.config.grip
        return next(a for a in (toward_object, self.config.n_actions - 1, self.config.grip) if mask[a])

    def start(self, obs, mask):
        return self._act(mask)

    def step(self, reward, obs, mask):
        return self._act(mask)

    def end(self, reward):
        self.episodes += 1

    def truncate(self, reward, obs, mask):
        self.episodes += 1

    def abandon(self):
        pass

    def greedy_action(self, obs, mask):
        return self._act(mask)

    def state_arrays(self):
        return {"nothing": np.zeros(1)}

    def state_header(self):
        return {"episodes": self.episodes}


# ----- a gesture classifier: a plain threshold on the roll --------------------------------------------------------
class ThresholdClassifier:
    def __init__(self, settings: Any) -> None:
        self.threshold_deg = settings.up_max_deg

    def classify(self, sample, now):
        if sample is None:
            return Gesture.UNKNOWN
        return Gesture.UP if sample.roll_deg < self.threshold_deg else Gesture.DOWN


# ----- a hand driver: a toy hand with the kinematic rules -------------------------------------------------------
class ToyHand(Device):
    def __init__(self, spec: TaskSpec) -> None:
        super().__init__()
        self.hand = SimHand(spec, KinematicArm(spec))
        self.spec = spec

    async def _connect(self) -> Capabilities:
        return Capabilities(self.spec.grip_widths_mm, self.spec.positions, name="toy")

    async def _read_state(self) -> DeviceState:
        return self.hand.state()

    async def _execute(self, command: Command) -> DeviceState:
        return self.hand.execute(command)

    async def _close(self) -> None:
        pass


async def test_a_new_learner_and_classifier_run_in_the_loop_and_the_learner_saves_and_loads(monkeypatch, tmp_path):
    monkeypatch.setitem(LEARNERS, ConstantGrip.kind, ConstantGrip)  # the registry line
    monkeypatch.setitem(CLASSIFIERS, "threshold", ThresholdClassifier)  # the registry line
    settings = parse_settings({"learner": {"kind": "constant"}, "classifier": {"kind": "threshold"}})
    spec = TaskSpec()
    learner = make_learner(settings.learner.kind, spec.n_actions, settings.learner.options(), 0)
    classifier = make_classifier(settings.classifier)
    assert isinstance(learner, ConstantGrip) and isinstance(classifier, ThresholdClassifier)
    clock = VirtualClock()
    user = SimulatedUser(spec, UserProfile(), preference=(1, 3), seed=1, clock=clock.now)
    device = SimArmDevice(spec, backend="kinematic")
    loop = ControlLoop(device, learner, Task(spec), user, user, classifier, clock,
                       SimEpisodes(device.place_object, user, spec.n_objects, seed=3),
                       checkpoint=tmp_path / "c.npz", observers=[UserWatches(user)])
    records = await loop.run(3)
    assert len(records) == 3 and all(r.final_grip == 0 for r in records)
    again = load(save(learner, tmp_path / "c.npz"), expect=learner.config)
    assert isinstance(again, ConstantGrip) and again.episodes == 3


def test_a_new_hand_driver_runs_from_the_command_line(monkeypatch, capsys):
    async def toy(settings, args, task, stack):
        dev = ToyHand(task.spec)
        await dev.connect()
        stack.push_async_callback(dev.close)
        return dev, dev.hand.place_object

    monkeypatch.setitem(wiring.DEVICES, "toy", toy)  # the registry line
    assert main(["run", "--device", "toy", "--fast", "--episodes", "2", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["device"] == "toy" and summary["episodes"] == 2


def test_an_unknown_kind_is_a_one_line_config_error():
    from gripdrive.config import ConfigError

    for section in ("learner", "classifier"):
        with pytest.raises(ConfigError, match="kind"):
            parse_settings({section: {"kind": "telepathy"}})
