"""Training and evaluation configurations: JSON files in ``models/configs/``.

``load_config("demo")`` reads ``models/configs/demo.json``; a path to a JSON
file works too. Every field has a default (the full protocol of the paper), so
a file only lists what it changes. ``overrides`` take dotted keys
(``{"train.epochs": 2}``) so that tests and the command line can shrink a run
without another file.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hmpo.models.variants import VARIANTS

CONFIG_DIR = Path(__file__).parent / "configs"
HORIZONS = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0)


@dataclass
class DataConfig:
    """What the Dataset renders: crop size, history length, prediction horizons."""

    crop: int = 224
    history: int = 4
    horizons: tuple[float, ...] = HORIZONS
    seed: int = 0
    num_workers: int = 0
    # "sample": every history frame in the current frame's crop; "frame": each in its own
    # (hmpo.loaders.dataset.OcclusionDataset, crop_anchor).
    crop_anchor: str = "sample"
    # "recorded": crops box every recorded joint; "visible": on augmented rows only the joints
    # the robot leaves in view (hmpo.loaders.dataset.OcclusionDataset, crop_joints).
    crop_joints: str = "recorded"


@dataclass
class BackboneConfig:
    """The image encoders: one ResNet-18 per image channel.

    ``weights`` is a local torchvision ResNet-18 state dict (ImageNet for the paper, width
    64 only); ``pretrained`` is an encoders file of ``hmpo pretrain`` (one encoder per image
    channel, pretrained on proxy tasks on sequences disjoint from the evaluated ones,
    :mod:`hmpo.models.pretrain`). ``trainable="auto"`` freezes the backbones when either is
    given and trains them from scratch otherwise. Frozen backbones have their features
    computed once and cached (``cache_features``).
    """

    width: int = 64
    features: int = 1000
    weights: str | None = None
    pretrained: str | None = None
    trainable: bool | str = "auto"
    cache_features: bool = True
    extract_batch_size: int = 32

    def is_trainable(self) -> bool:
        if self.trainable == "auto":
            return self.weights is None and self.pretrained is None
        if isinstance(self.trainable, bool):
            return self.trainable
        raise ValueError(
            f"backbone.trainable must be true, false or 'auto', not {self.trainable!r}"
        )


@dataclass
class NetworkConfig:
    """Section 4.1: the fully connected layer of 1,000 and the LSTM after it."""

    fc: int = 1000
    lstm_hidden: int = 512
    lstm_layers: int = 1
    dropout: float = 0.2
    # Image variants also see where their crop lies in the frame (``crop_window``): a crop
    # around the person hides where in the room they stand, which the paper's full frames show.
    crop_window: bool = True
    # Image variants without the skeleton start from a pose read off the current frame through
    # the camera (HMPONet.image_pose) instead of the training mean pose.
    image_pose: bool = True
    # How the FC layer reads the skeleton channel (HMPONet.skeleton_input): "relative" (to the
    # current pose, with the measured mask) or "zeroed" (the paper's literal input: hidden
    # joints at 0). Relative was better on the demo at every horizon (models/README.md).
    skeleton_input: str = "relative"
    # Skeleton variants add a learned share of each joint's measured velocity to the pose the
    # joint head's offsets start from (HMPONet.reference; 0 at initialisation: zero velocity).
    velocity_reference: bool = True
    # Skeleton + image variants place a joint not measured now at a learned blend, per how
    # long ago it was last measured, of the skeleton's estimate and the image pose
    # (HMPONet.blend_hidden; at initialisation: the skeleton's where the history measured the
    # joint, the image pose where it never did). Off: on the demo it helped at 0.5 s and cost
    # HMPO at 1-1.5 s (models/README.md).
    blend_hidden_joints: bool = False
    # Variants with colour or depth pass those features through a learned residual map from
    # all of the frame's image features (HMPONet.restore); with cached features the map is
    # trained towards the features of the same frame without the robot (the robot-free twin;
    # ``loss.restored_features``). What the arm covers, seen in the occlusion channels, can
    # then be discounted before the LSTM. Off by default (models/README.md).
    restore_features: bool = False
    # Who reads the occlusion channels' features: "network" (the FC layer, the image pose and
    # the restoration map: the paper's input) or "restorer" (only the restoration map, which
    # uses them to see what the arm covers; needs ``restore_features``).
    occlusion_features: str = "network"


@dataclass
class LossConfig:
    """Weights of the four heads' losses."""

    joints: float = 1.0
    action: float = 1.0
    occlusion: float = 0.5
    confidence: float = 0.5
    # The image pose of image variants against the current frame's tracked skeleton.
    current_pose: float = 1.0
    # An augmented sample's predicted joints against the network's own prediction on the
    # original (robot-free) sample of the same frame, held fixed (cached features only).
    twin_consistency: float = 0.0
    # The joint loss of occluded frames (augmented, a joint hidden in the current frame; the
    # evaluation's occluded frames) weighted this much against the others (1: the paper's).
    occluded_weight: float = 1.0
    # With ``network.restore_features``: the mean squared error of the restored colour and
    # depth features (standardised) against those of the robot-free twin (an original sample:
    # itself), per history frame.
    restored_features: float = 1.0
    # The image pose's loss (``current_pose``) against the current frame of the robot-free
    # twin, the joints the arm hides included (cached features only), instead of the joints
    # the augmented frame itself measured.
    current_pose_twin: bool = False


@dataclass
class TrainConfig:
    """Optimiser and schedule; ``seed`` fixes initialisation, shuffling and dropout.

    ``validate_every``: the validation fold is scored after every that many epochs and after
    the last one (the weights do not depend on it; 1: every epoch)."""

    epochs: int = 30
    batch_size: int = 32
    lr: float = 1e-3
    weight_decay: float = 1e-4
    grad_clip: float = 5.0
    seed: int = 0
    schedule: str = "cosine"
    threads: int | None = None
    validate_every: int = 1


@dataclass
class EKFConfig:
    """Noise model of the joint-angle EKF baseline (SI units: m, rad, s)."""

    measurement_std: float = 0.03
    root_acc_std: float = 1.0
    angle_acc_std: float = 2.0
    initial_velocity_std: float = 1.0
    initial_angle_rate_std: float = 3.0
    iterations: int = 1


@dataclass
class TuningConfig:
    """Grids of the tuned baselines (``ekf_tuned``, ``constant_velocity_damped``), searched by
    leave-one-training-fold-out on the training folds of each evaluated fold.

    ``ekf_noise_scales`` multiply the ``ekf`` section's accelerations (root and angles);
    ``decay_s`` are time constants (s) with which the current rates relax to rest in the
    forward run (``null``: constant rates, the paper's model; 0: no motion); each horizon
    then moves a share ``k / blend_steps`` (k = 0 ... blend_steps) toward the last measured
    pose, 1 being zero velocity. At most ``max_samples`` training samples, spread evenly
    over the training folds, are scored.
    """

    ekf_noise_scales: tuple[float, ...] = (0.1, 0.3, 1.0)
    decay_s: tuple[float | None, ...] = (0.0, 0.1, 0.25, 0.5, 1.0, 2.0, 4.0, None)
    blend_steps: int = 20
    max_samples: int = 1200


@dataclass
class EvalConfig:
    """The cross-validation protocol: which folds, variants and baselines."""

    folds: tuple[int, ...] = (0, 1, 2, 3, 4)
    variants: tuple[str, ...] = tuple(VARIANTS)
    baselines: tuple[str, ...] = (
        "ekf",
        "ekf_tuned",
        "constant_velocity",
        "constant_velocity_damped",
        "zero_velocity",
        "training_mean",
    )
    batch_size: int = 64
    # Processes that train the variants and folds at once (CPU, cached features only).
    train_workers: int = 1
    note: str = ""


@dataclass
class Config:
    """A whole run: data, backbone, network, loss, training, EKF, baseline tuning, evaluation."""

    name: str = "default"
    data: DataConfig = field(default_factory=DataConfig)
    backbone: BackboneConfig = field(default_factory=BackboneConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    ekf: EKFConfig = field(default_factory=EKFConfig)
    tuning: TuningConfig = field(default_factory=TuningConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)

    def to_dict(self) -> dict[str, Any]:
        return json.loads(json.dumps(dataclasses.asdict(self)))

    def digest(self, *sections: str) -> str:
        """A short hash of the named sections (all when none), for cache and run identity."""
        d = self.to_dict()
        if sections:
            d = {s: d[s] for s in sections}
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def _build(cls, values: dict[str, Any], where: str):
    hints = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in values.items():
        if key not in hints:
            raise KeyError(f"unknown config key {where}{key!r}; known: {sorted(hints)}")
        default = getattr(cls(), key)
        if dataclasses.is_dataclass(default):
            kwargs[key] = _build(type(default), value, f"{where}{key}.")
        elif isinstance(default, tuple):
            kwargs[key] = tuple(value)
        else:
            kwargs[key] = value
    return cls(**kwargs)


def _set_dotted(tree: dict[str, Any], key: str, value: Any) -> None:
    parts = key.split(".")
    node = tree
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = value


def config_path(name_or_path: str | os.PathLike) -> Path:
    path = Path(name_or_path)
    if path.suffix == ".json" and path.is_file():
        return path
    candidate = CONFIG_DIR / f"{name_or_path}.json"
    if candidate.is_file():
        return candidate
    known = sorted(p.stem for p in CONFIG_DIR.glob("*.json"))
    raise FileNotFoundError(f"no config {name_or_path!r} (a JSON path or one of {known})")


def load_config(
    name_or_path: str | os.PathLike = "default", overrides: dict[str, Any] | None = None
) -> Config:
    """Read a configuration by name or path and apply dotted ``overrides``."""
    tree = json.loads(config_path(name_or_path).read_text())
    tree.pop("comment", None)
    for key, value in (overrides or {}).items():
        _set_dotted(tree, key, value)
    config = _build(Config, tree, "")
    for v in config.eval.variants:
        if v not in VARIANTS:
            raise KeyError(f"unknown variant {v!r} in eval.variants")
    return config
