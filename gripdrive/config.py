"""Every setting as a pydantic model, loadable from TOML; one ConfigError line for anything wrong.

The models validate and document; the runtime objects (TaskSpec, AgentConfig, ...) stay plain dataclasses
so the embeddable learner never needs pydantic.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import AliasChoices, BaseModel, ConfigDict, Field, ValidationError, model_validator

from .learner import PRODUCT_LEARNER, PRODUCT_STEP_REWARD, AgentConfig, learner_class
from .learner.features import CONTEXT_FIELDS
from .protocol import ACK_RETRIES, ACK_TIMEOUT_S, HOST_SUPERVISION_S
from .protocol.schema import MAX_NODE
from .sensing.base import RollClassifier
from .sensing.registry import CLASSIFIERS
from .task import TaskSpec

PositiveFloat = Annotated[float, Field(gt=0)]


class ConfigError(Exception):
    """A setting is wrong. ``str()`` is one line naming the field."""


class _Section(BaseModel):
    # NaN and infinities are refused everywhere: one would poison the learner's weights and then its file.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


_TASK = TaskSpec()  # the defaults are the runtime dataclasses', typed once there
_ROLL = RollClassifier()


class TaskSettings(_Section):
    grip_widths_mm: list[PositiveFloat] = Field(default=list(_TASK.grip_widths_mm), min_length=1,
                                                description="preset opening of each grip, mm")
    grip_stroke_mm: PositiveFloat = Field(_TASK.grip_stroke_mm, description="how far a grip closes from its "
                                                                            "opening, mm")
    object_sizes_mm: list[PositiveFloat] = Field(default=list(_TASK.object_sizes_mm), min_length=1,
                                                 description="width of each object class, mm")
    positions: int = Field(_TASK.positions, ge=1, le=100, description="steps from the station to the object")
    press_reward: float = Field(_TASK.press_reward, le=0, description="reward per explicit press")
    step_reward: float = Field(PRODUCT_STEP_REWARD, le=0,
                               description="reward per tick (the product's step cost; 0 in the seed)")
    completion_reward: float = _TASK.completion_reward
    max_steps: int = Field(_TASK.max_steps, ge=1, description="ticks before an episode is truncated")

    def spec(self) -> TaskSpec:
        return TaskSpec(tuple(self.grip_widths_mm), self.grip_stroke_mm, tuple(self.object_sizes_mm),
                        self.positions, self.press_reward, self.step_reward, self.completion_reward,
                        self.max_steps)


ContextField = Literal["position", "returning", "grip_age"]
assert set(ContextField.__args__) == set(CONTEXT_FIELDS)  # type: ignore[attr-defined]


class LearnerSettings(_Section):
    """The product learner's defaults (gripdrive.learner.product); docs/seed.toml sets the seed's. The fields
    after ``kind`` configure SARSA(λ); another kind of learner takes what it needs of them."""

    kind: str = Field("sarsa", description="which learner (gripdrive.learner.registry)")
    features: Literal["siv", "baseline", "nosiv"] = "siv"
    alpha: float = Field(0.5, gt=0, le=1, description="step size on Q(s,a) (divided over active features)")
    gamma: float = Field(1.0, ge=0, le=1)
    lam: float = Field(PRODUCT_LEARNER["lam"], ge=0, le=1, description="trace decay lambda")
    epsilon: float = Field(PRODUCT_LEARNER["epsilon"], ge=0, le=1)
    policy: Literal["egreedy", "softmax"] = "egreedy"
    temperature: PositiveFloat = 0.1
    trace: Literal["accumulating", "replacing", "true_online"] = PRODUCT_LEARNER["trace"]
    q_learning: bool = False
    numtilings: int = Field(PRODUCT_LEARNER["numtilings"], ge=1, le=64, description="tilings per tiling group")
    table_size: int = Field(PRODUCT_LEARNER["table_size"], ge=8, le=1 << 20)
    alpha_per_feature: bool = True
    bias: bool = Field(True, description="the seed's bias feature: one always-active weight per action")
    context: list[ContextField] = Field(list(PRODUCT_LEARNER["context"]),
                                        description="fields tiled with the feature set's ([] = the seed)")
    tile_widths: dict[str, PositiveFloat] = Field(dict(PRODUCT_LEARNER["tile_widths"]),
                                                  description="tile width per field, in its units")
    extra_tilings: list[list[str]] = Field([list(g) for g in PRODUCT_LEARNER["extra_tilings"]],
                                           description="more tilings over subsets of the fields ([] = the seed)")

    @model_validator(mode="after")
    def _learnable(self) -> LearnerSettings:
        try:  # the learner's own checks (its kind, a step size that diverges, an unknown tile width, ...)
            learner_class(self.kind).config_from(2, self.options(), 0)
        except (ValueError, KeyError, TypeError) as e:
            raise ValueError(str(e).strip("'\"")) from None
        return self

    def options(self) -> dict[str, Any]:
        """The settings as the learner class takes them (``config_from``)."""
        return {**self.model_dump(exclude={"kind"}), "context": tuple(self.context),
                "extra_tilings": tuple(tuple(g) for g in self.extra_tilings)}

    def agent_config(self, n_actions: int, seed: int) -> AgentConfig:
        """The SARSA(λ) configuration these settings describe."""
        return AgentConfig(n_actions=n_actions, seed=seed, **self.options())


class ClassifierSettings(_Section):
    """Hand roll → thumbs up / down. Defaults: right hand, Leap convention (thumbs up at -90°)."""

    kind: str = Field("roll", description="which gesture classifier (gripdrive.sensing.registry)")
    up_min_deg: float = Field(_ROLL.up_min_deg, ge=-180, le=180)
    up_max_deg: float = Field(_ROLL.up_max_deg, ge=-180, le=180)
    down_min_deg: float = Field(_ROLL.down_min_deg, ge=-180, le=180)
    down_max_deg: float = Field(_ROLL.down_max_deg, ge=-180, le=180)
    hysteresis_deg: float = Field(_ROLL.hysteresis_deg, ge=0, le=45)
    min_confidence: float = Field(_ROLL.min_confidence, ge=0, le=1)
    stale_after_s: PositiveFloat = Field(_ROLL.stale_after_s, description="no fresh sample for this long → UNKNOWN")

    @model_validator(mode="after")
    def _ordered(self) -> ClassifierSettings:
        if not self.up_min_deg < self.up_max_deg:
            raise ValueError("up_min_deg must be below up_max_deg")
        if not self.down_min_deg < self.down_max_deg:
            raise ValueError("down_min_deg must be below down_max_deg")
        if self.kind not in CLASSIFIERS:
            raise ValueError(f"kind: unknown classifier {self.kind!r} (known: {', '.join(sorted(CLASSIFIERS))})")
        return self


class UserSettings(_Section):
    """The simulated user (sim_devices.user)."""

    preference: list[int] | None = Field(None, description="grip index per object class; None = random")
    gesture_delay_ticks: tuple[int, int] = Field((1, 3), description="uniform range, inclusive")
    press_delay_ticks: tuple[int, int] = Field((2, 4), description="uniform range, inclusive")
    gesture_error_rate: float = Field(0.05, ge=0, le=1)
    dropout_rate: float = Field(0.02, ge=0, le=1, description="chance per tick the hand is out of view")
    roll_noise_deg: float = Field(8.0, ge=0, le=90)
    press_miss_rate: float = Field(0.0, ge=0, le=1, description="chance the user forgets to press")
    change_at_episode: int | None = Field(None, ge=0, description="episode at which preference changes")
    changed_preference: list[int] | None = None
    press_after_failed_grasp: bool = Field(True, description="a failed grasp with an unwanted grip is pressed "
                                                             "even though the arm returns by itself")
    patience_ticks: int = Field(30, ge=0, description="press when an episode has run this many ticks without "
                                                      "a grasp, and every as many after; 0: never")
    gesture_flip_rate: float = Field(0.05, ge=0, le=1, description="chance a new grip's verdict first comes out "
                                                                   "wrong and is corrected")
    gesture_flip_ticks: tuple[int, int] = Field((1, 2), description="how long such a slip lasts, ticks")
    rest_at_episode_start: bool = Field(True, description="the user's hand is flat when a new object is placed")

    @model_validator(mode="after")
    def _ranges(self) -> UserSettings:
        for name in ("gesture_delay_ticks", "press_delay_ticks", "gesture_flip_ticks"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise ValueError(f"{name} must be 0 <= low <= high")
        return self


class LoopSettings(_Section):
    rate_hz: float = Field(10.0, gt=0, le=1000)
    realtime_priority: int | None = Field(None, ge=1, le=99,
                                          description="SCHED_FIFO priority for real-time runs (needs root)")
    command_timeout_s: PositiveFloat = 0.5
    log_ticks: bool = False


class CanSettings(_Section):
    # Unset: python-can's own configuration (~/.canrc, CAN_INTERFACE, ...), then socketcan on vcan0.
    interface: str | None = Field(None, description="python-can interface; unset: python-can's configuration")
    channel: str | None = Field(None, description="CAN channel; unset: python-can's configuration, then vcan0")
    bitrate: Literal[500_000, 1_000_000] | None = Field(None, description="bit rate; unset: python-can's "
                                                        "configuration, then the interface's own")
    node_id: int = Field(1, ge=1, le=MAX_NODE)
    ack_timeout_s: PositiveFloat = Field(ACK_TIMEOUT_S, validation_alias=AliasChoices("ack_timeout_s",
                                                                                      "command_timeout_s"),
                                         description="wait for an ACK this long per try, then repeat "
                                                     "(command_timeout_s: its old, deprecated name)")
    retries: int = Field(ACK_RETRIES, ge=0, le=10, description="repeats of a command after the first try")
    heartbeat_timeout_s: PositiveFloat = Field(HOST_SUPERVISION_S,
                                               description="no HEARTBEAT for this long: the hand is lost")


class SensorSettings(_Section):
    leap_url: str = Field("ws://127.0.0.1:6437/v6.json", pattern=r"^wss?://[^\s/]+",
                          description="the Leap service's WebSocket, ws://host:port/v6.json")
    side: Literal["right", "left"] = Field("right", validation_alias=AliasChoices("side", "hand"),
                                           description="which of the user's hands gives the gesture "
                                                       "(hand: its old, deprecated name)")
    serial_port: str = "/dev/ttyACM0"
    serial_baudrate: int = Field(115200, gt=0)


class Settings(_Section):
    task: TaskSettings = TaskSettings()
    learner: LearnerSettings = LearnerSettings()
    classifier: ClassifierSettings = ClassifierSettings()
    user: UserSettings = UserSettings()
    loop: LoopSettings = LoopSettings()
    can: CanSettings = CanSettings()
    sensor: SensorSettings = SensorSettings()

    @model_validator(mode="after")
    def _consistent(self) -> Settings:
        n_grips, n_objects = len(self.task.grip_widths_mm), len(self.task.object_sizes_mm)
        for name in ("preference", "changed_preference"):
            pref = getattr(self.user, name)
            if pref is None:
                continue
            if len(pref) != n_objects or not all(0 <= g < n_grips for g in pref):
                raise ValueError(f"user.{name} needs one grip index in 0..{n_grips - 1} per object class "
                                 f"({n_objects})")
        return self


def format_validation_error(err: ValidationError, prefix: str = "") -> str:
    first = err.errors()[0]
    loc = ".".join(str(p) for p in (*([prefix] if prefix else []), *first["loc"]))
    msg = first["msg"].removeprefix("Value error, ")
    got = first.get("input")
    shown = "" if isinstance(got, dict) or got is None else f" (got {got!r})"
    return f"{loc or 'config'}: {msg}{shown}"


def parse_settings(data: dict[str, Any]) -> Settings:
    try:
        return Settings.model_validate(data)
    except ValidationError as e:
        raise ConfigError(format_validation_error(e)) from None


def load_settings(path: str | Path | None, overrides: dict[str, dict[str, Any]] | None = None) -> Settings:
    """Settings from a TOML file (or defaults), with per-section overrides from the command line."""
    data: dict[str, Any] = {}
    if path is not None:
        p = Path(path)
        try:
            data = tomllib.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ConfigError(f"{p}: no such config file") from None
        except (OSError, UnicodeDecodeError) as e:
            raise ConfigError(f"{p}: cannot read ({e})") from None
        except tomllib.TOMLDecodeError as e:
            raise ConfigError(f"{p}: not valid TOML ({e})") from None
    for section, values in (overrides or {}).items():
        if not isinstance(data.get(section, {}), dict):
            raise ConfigError(f"{section}: must be a table")
        data[section] = {**data.get(section, {}), **values}
    return parse_settings(data)
