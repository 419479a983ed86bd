"""Typed settings per object set, loaded from small YAML files and validated with one clear error.

Each object set (``suspension``, ``teeth``, ``ycb``, ``blocks``) has ``configs/<set>.yaml`` inside the
package; keys a set's file leaves out take the defaults of the dataclasses below. A user may pass
their own YAML file instead of a set name, which starts from a set (``base: SET``) and changes only the
keys it names, and ``--set section.key=value`` changes one key (:func:`load_config`). Every unknown
key, wrong type, non-finite number or out-of-range value raises :class:`~stablegrasp.errors.UserError`
naming the key, so a typo never silently falls back to a default.

Units are SI (metres, radians, seconds) unless a field's comment says otherwise.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any, Sequence

import yaml

from stablegrasp.errors import UserError
from stablegrasp.validation import from_plain

MAX_HEIGHTMAP_PIXELS = 512
MAX_CAMERA_PIXELS = 8192  # per side of a depth image

OBJECT_SETS = ("suspension", "teeth", "ycb", "blocks")
MAX_SEED = 2**32 - 1  # of a run or a scene: numpy's and torch's usual seed range


@dataclass(frozen=True)
class HeightmapConfig:
    """The square box around the target that the state covers."""

    size_m: float = 0.32  # side of the box, metres
    resolution_m: float = 0.004  # metres per pixel

    @property
    def pixels(self) -> int:
        return int(round(self.size_m / self.resolution_m))

    def validate(self) -> None:
        _positive(self, "size_m", "resolution_m")
        if self.pixels > MAX_HEIGHTMAP_PIXELS:  # 16 rotations of a larger canvas would not fit in memory
            raise UserError(f"heightmap.size_m / heightmap.resolution_m gives {self.pixels} pixels a side; "
                            f"at most {MAX_HEIGHTMAP_PIXELS}")
        if abs(self.pixels * self.resolution_m - self.size_m) > 1e-6:
            raise UserError(
                f"heightmap.size_m ({self.size_m}) must be a whole number of heightmap.resolution_m "
                f"({self.resolution_m})"
            )


@dataclass(frozen=True)
class EntropyConfig:
    """Histogram of heightmap values (paper eq. 1) and the push threshold found by calibration."""

    bins: int = 32
    max_height_m: float = 0.10  # upper edge of the last bin; heights above fall into it
    threshold: float = 0.5  # nats; push when H(heightmap) > threshold
    # The gate also pushes where the open fingers cannot reach the target clear of its neighbours
    # (policy.selection.gated_primitive): blocks packed at one height, which the entropy reads as uncluttered.
    finger_check: bool = False

    def validate(self) -> None:
        _positive(self, "bins", "max_height_m")
        if self.threshold < 0:
            raise UserError("entropy.threshold must be >= 0")


@dataclass(frozen=True)
class RewardConfig:
    """Grasp stability reward (paper eq. 3) in the units :mod:`stablegrasp.learning.rewards` states (cm and rad by default)."""

    alpha: float = 0.5
    beta: float = 0.5
    drift_unit_m: float = 0.01  # Δx, Δy are divided by this before eq. 3: 0.01 means centimetres
    rotation_unit_rad: float = 1.0  # Δq is divided by this: 1.0 means radians
    vpg_push_reward: float = 0.5
    vpg_grasp_reward: float = 1.0
    change_threshold_m: float = 0.01  # a heightmap cell moved more than this counts as a change
    change_min_pixels: int = 20  # VPG: a push "changed the scene" when more cells than this changed

    def validate(self) -> None:
        _positive(self, "drift_unit_m", "rotation_unit_rad", "change_threshold_m")
        if self.alpha < 0 or self.beta < 0:
            raise UserError("reward.alpha and reward.beta must be >= 0")


@dataclass(frozen=True)
class CameraConfig:
    """The wrist depth camera: RealSense L515 depth intrinsics, scaled to a chosen resolution."""

    width: int = 160  # pixels; the L515 gives 640x480, a lower resolution is faster in simulation
    height: int = 120
    hfov_deg: float = 70.0
    vfov_deg: float = 55.0
    capture_height_m: float = 0.45  # camera height above the work surface when capturing
    min_range_m: float = 0.25  # the L515's minimum range; nearer returns are invalid
    max_range_m: float = 9.0

    def validate(self) -> None:
        _positive(self, "width", "height", "hfov_deg", "vfov_deg", "capture_height_m", "max_range_m")
        for name in ("hfov_deg", "vfov_deg"):
            if getattr(self, name) >= 170:
                raise UserError(f"camera.{name} must be < 170 degrees for a pinhole camera, not {getattr(self, name)}")
        if max(self.width, self.height) > MAX_CAMERA_PIXELS:
            raise UserError(f"camera.width and camera.height must be at most {MAX_CAMERA_PIXELS} pixels")


LAYOUTS = ("packed", "bin", "clutter", "rows", "covered")


@dataclass(frozen=True)
class SceneConfig:
    """How a scene of this set is laid out around its target."""

    layout: str = "packed"  # packed | bin | clutter | rows | covered
    min_objects: int = 7
    max_objects: int = 7
    spread_m: float = 0.08  # radius around the target within which neighbours are placed
    settle_s: float = 1.0  # simulated time to let a dropped scene come to rest

    def validate(self) -> None:
        if self.layout not in LAYOUTS:
            raise UserError(f"scene.layout must be one of {', '.join(LAYOUTS)}, not {self.layout!r}")
        _positive(self, "min_objects", "max_objects", "spread_m")
        if self.min_objects > self.max_objects:
            raise UserError("scene.min_objects must be <= scene.max_objects")


@dataclass(frozen=True)
class PrimitiveConfig:
    """Geometry of the grasp and push primitives."""

    push_length_m: float = 0.10
    push_height_m: float = 0.015  # fingertip height above the heightmap surface at the push start
    grasp_depth_m: float = 0.02  # how far below the chosen surface point the fingertips go
    lift_height_m: float = 0.20
    hold_s: float = 0.5
    # Keep the grasps to the cells where the target is the top surface, where any such grasp is feasible
    # (world.env.GraspEnv.action_mask): the simulated env's target mask, from its instance segmentation;
    # not the paper's method, so off by default. The networks' input is the same either way.
    grasp_on_target: bool = False

    def validate(self) -> None:
        _positive(self, "push_length_m", "lift_height_m", "hold_s")
        for name in ("push_height_m", "grasp_depth_m"):
            if not 0 <= getattr(self, name) <= 0.1:
                raise UserError(f"primitive.{name} must be 0 to 0.1 m, not {getattr(self, name)}")


@dataclass(frozen=True)
class LearningConfig:
    """Deep Q-learning as VPG; values recorded with every run."""

    rotations: int = 16
    discount: float = 0.5
    learning_rate: float = 1e-4
    weight_decay: float = 2e-5
    epsilon_start: float = 0.5
    epsilon_end: float = 0.1
    epsilon_decay_steps: int = 2000
    replay_capacity: int = 5000
    # Replay: replay_ratio gradient updates per action, each on replay_batch samples drawn by surprise,
    # trained together at their executed rotations (1 and 1: VPG's one replayed sample per action). 4,
    # chosen by the benchmark on every set (README, "0.6.0"): at 1 VPG never learnt on teeth and both
    # methods were under-trained for what they saw; the same value for every method.
    replay_ratio: int = 4
    replay_batch: int = 1
    # --workers N: each rollout actor runs this many actions with one copy of the policy, then takes
    # the learner's latest weights (its actions are at most this many of its own actions stale).
    actor_sync_every: int = 4
    # The action prior adds s / prior_height_unit_m to Q (eq. 5). 1.0: s in metres, the paper's literal
    # form, which adds at most a few hundredths to a Q of up to 1 and so only breaks ties; the first
    # shipped weights divided by entropy.max_height_m, which adds up to 1 and pulled grasps to the
    # highest point whatever Q said (their weights files record it).
    prior_height_unit_m: float = 1.0
    # Phase 1 (ours; VPG with --two-phase): grasps on the target alone. The paper ends it "once the
    # grasping model has converged" and says no more. By default it ends at the first episode end at
    # which the last phase1_window grasps held the target phase1_success of the time, or after
    # phase1_max_steps actions. phase1_steps, where set, replaces that rule by a fixed length (to the
    # first episode end at or after it): ours' exploration grasps land on the target (the prior's
    # occupied cells) and hold before the greedy ones do, so the rule can pass before the grasp
    # network has learnt; suspension sets 1000 (docs/diagnosis.md, "0.7.0").
    phase1_max_steps: int = 1500
    phase1_window: int = 50
    phase1_success: float = 0.85
    phase1_steps: int | None = None
    # Training observations centred this far off the target (standard deviation per axis, metres),
    # as perception's centre is in the task planner's loop; evaluation keeps them on it. 0: on it.
    centre_error_m: float = 0.0
    checkpoint_every: int = 50

    def validate(self) -> None:
        _positive(self, "rotations", "learning_rate", "replay_capacity", "replay_batch", "checkpoint_every",
                  "prior_height_unit_m", "actor_sync_every")
        _positive(self, "phase1_window")
        for name in ("replay_ratio", "epsilon_decay_steps", "phase1_max_steps"):
            if getattr(self, name) < 0:
                raise UserError(f"learning.{name} must be >= 0, not {getattr(self, name)}")
        if self.rotations % 2:
            raise UserError("learning.rotations must be even (grasps are symmetric under half a turn)")
        if not 0 <= self.discount < 1:
            raise UserError("learning.discount must be in [0, 1)")
        if not 0 <= self.centre_error_m <= 0.02:
            raise UserError(f"learning.centre_error_m must be in [0, 0.02] metres, not {self.centre_error_m}")
        if self.phase1_steps is not None and self.phase1_steps < 0:
            raise UserError(f"learning.phase1_steps must be >= 0 or null, not {self.phase1_steps}")
        for name in ("epsilon_start", "epsilon_end", "phase1_success"):
            if not 0 <= getattr(self, name) <= 1:
                raise UserError(f"learning.{name} must be in [0, 1]")


@dataclass(frozen=True)
class ObjectSetConfig:
    """Everything that varies between object sets."""

    name: str = "suspension"
    action_budget: int = 10
    surface: str = "table"  # table | bin: what the heightmap measures heights from
    heightmap: HeightmapConfig = field(default_factory=HeightmapConfig)
    entropy: EntropyConfig = field(default_factory=EntropyConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    primitive: PrimitiveConfig = field(default_factory=PrimitiveConfig)
    learning: LearningConfig = field(default_factory=LearningConfig)

    def validate(self) -> None:
        _positive(self, "action_budget")
        if self.surface not in ("table", "bin"):
            raise UserError(f"surface must be table or bin, not {self.surface!r}")
        if self.scene.layout in ("rows", "covered") and self.surface != "table":
            raise UserError(f"scene.layout={self.scene.layout} stands parts edge to edge on a table; {self.name}'s lie in a bin")
        if self.scene.layout == "covered" and self.scene.min_objects < 2:
            raise UserError("scene.layout=covered lays a block on the target: scene.min_objects must be >= 2")
        for f in fields(self):
            value = getattr(self, f.name)
            if dataclasses.is_dataclass(value):
                section: Any = value  # each section has validate(); is_dataclass's narrowing knows nothing of it
                section.validate()

    def replace(self, **changes: Any) -> "ObjectSetConfig":
        """A copy with top-level fields or ``section.key`` paths changed, validated."""
        nested: dict[str, dict[str, Any]] = {}
        top: dict[str, Any] = {}
        for key, value in changes.items():
            section, _, sub = key.partition(".")
            if sub:
                nested.setdefault(section, {})[sub] = value
            else:
                top[key] = value
        for section, values in nested.items():
            top[section] = dataclasses.replace(getattr(self, section), **values)
        cfg = dataclasses.replace(self, **top)
        cfg.validate()
        return cfg


def load_config(objects: str, overrides: Sequence[str] = ()) -> ObjectSetConfig:
    """The settings of an object set by name, or of a user's YAML file by path, with ``overrides``
    (``section.key=value``, the value read as YAML) applied on top; validated as a whole.

    A user's file says which set it starts from, ``base: SET``, and changes only the keys it names:
    a file without a base would take the code's defaults for every key it leaves out (a 0.32 m box
    where the set has 0.20 m), so it is refused.
    """
    raw, source = _raw_settings(objects)
    for override in overrides:
        key, sep, text = override.partition("=")
        if not sep or not key.strip():
            raise UserError(f"--set {override!r}: expected section.key=value")
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError:
            raise UserError(f"--set {override!r}: the value is not valid YAML") from None
        *sections, name = key.strip().split(".")
        target = raw
        for section in sections:
            target = target.setdefault(section, {})
            if not isinstance(target, dict):
                raise UserError(f"--set {override!r}: {section} is not a section")
        target[name] = value
        source = f"{source} with --set"
    cfg = config_from_dict(raw, source)
    if cfg.name not in OBJECT_SETS:
        raise UserError(f"{source}: name must be one of {', '.join(OBJECT_SETS)}, not {cfg.name!r}")
    return cfg


def _raw_settings(objects: str) -> tuple[dict[str, Any], str]:
    """(plain settings, where they came from) of a set's name or a user's YAML file over its base."""
    if objects in OBJECT_SETS:
        return _parse_yaml(resources.files("stablegrasp.configs").joinpath(f"{objects}.yaml").read_text(),
                           f"configs/{objects}.yaml"), f"configs/{objects}.yaml"
    if not objects.endswith((".yaml", ".yml")):
        raise UserError(f"unknown object set {objects!r}; choose one of {', '.join(OBJECT_SETS)}")
    path = Path(objects)
    if not path.is_file():
        raise UserError(f"config file not found: {objects}")
    raw = read_settings_file(path)
    base = raw.pop("base", None)
    if base not in OBJECT_SETS:
        raise UserError(f"{objects}: say which set it starts from with `base: SET` ({', '.join(OBJECT_SETS)}), "
                        f"not {base!r}")
    merged, _ = _raw_settings(base)
    return _merged(merged, raw), objects


def read_settings_file(path: Path) -> dict[str, Any]:
    """The mapping in a UTF-8 YAML file (empty: {}); a binary file, bad YAML or a non-mapping is a
    UserError naming the file (shared by the object-set and the cell settings)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a text file (UTF-8 YAML expected)") from None
    return _parse_yaml(text, str(path))


def _parse_yaml(text: str, source: str) -> dict[str, Any]:
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        line = getattr(getattr(exc, "problem_mark", None), "line", None)
        where = f" line {line + 1}" if line is not None else ""
        raise UserError(f"{source}{where}: not valid YAML") from None
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise UserError(f"{source}: expected a mapping of settings")
    return raw


def _merged(base: dict[str, Any], changes: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``changes`` laid over it, section by section."""
    out = dict(base)
    for key, value in changes.items():
        out[key] = _merged(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def config_from_dict(raw: dict[str, Any], source: str = "config") -> ObjectSetConfig:
    """Build and validate an :class:`ObjectSetConfig` from plain data (a YAML file or a checkpoint)."""
    cfg = from_plain(ObjectSetConfig, raw, source)
    try:
        cfg.validate()
    except UserError as exc:
        raise UserError(f"{source}: {exc}") from None
    return cfg


def config_to_dict(cfg: ObjectSetConfig) -> dict[str, Any]:
    return dataclasses.asdict(cfg)


def _positive(obj: Any, *names: str) -> None:
    section = type(obj).__name__.removesuffix("Config").lower()
    for name in names:
        if getattr(obj, name) <= 0:
            raise UserError(f"{section}.{name} must be > 0, not {getattr(obj, name)!r}")
