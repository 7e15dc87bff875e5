"""The CNN + LSTM predictor of section 4.1, one class for all 8 input variants.

Per history frame: a ResNet-18 feature vector (1,000-d) of each image channel
the variant uses (colour, depth, occlusion colour, occlusion depth; one
backbone each), for skeleton variants the tracked skeleton vector (x, y, z
per joint, hidden joints zeroed) and, for image variants, where the crop lies
in the frame (``crop_window``, see :class:`~hmpo.models.config.NetworkConfig`),
concatenated into a fully connected layer of 1,000 and an LSTM. From the LSTM state at the current frame:

* ``action_logits`` (B, C): every class of the dataset including ``occluded``;
* ``joints`` (B, K, J, 3): future joint positions at the K horizons;
* ``occlusion_logits`` (B, K, J): degree of occlusion per joint and horizon
  (sigmoid 1 = hidden); its complement is the per-joint confidence;
* ``confidence_logit`` (B,): the frame's confidence value.

The joint and occlusion heads hold one independent linear map per horizon, so
the outputs of different time points have no connections between them.

Joints are predicted as offsets from a reference pose: for skeleton variants
the last measured position of each joint (joints never seen in the history:
the training mean pose moved onto the seen ones), so an untrained head is the
zero-velocity baseline, plus a learned per-horizon pull ``w_k`` towards the
training mean future pose and, with ``network.velocity_reference``, a learned per-horizon
share ``s_k`` of each joint's measured velocity ``v`` (the least-squares line through its
measured history positions, per history step): ``ref_k = last + w_k (mean_k - last) +
s_k v``, ``w_k = s_k = 0`` at initialisation (far horizons of fast motion can be closer to
the mean than to the current pose; near ones continue the motion, which the offsets alone
learnt too slowly to beat a tuned damped extrapolation at 0.5 s); variants without the
skeleton have no pose to start from and use the training mean future pose. The mean poses are buffers set
from the training split by :meth:`HMPONet.set_pose_prior`.

Image variants without the skeleton (``network.image_pose``) start from a pose read off the
current frame instead: a linear map from its image features and its crop window gives each
joint's place in the crop (offsets from the crop centre in crop sides) and its depth, which
the camera ray of the crop (``crop_window`` is in normalised camera coordinates) turns into a
3D position. At initialisation it is the training mean pose in the crop
(:meth:`HMPONet.set_crop_pose_prior`) at the training mean depth, placed where the crop is;
training adds the features' reading of the pose (the current frame's tracked skeleton
supervises it, ``loss.current_pose``; the network never sees it). The same pull towards the
mean future pose applies.

With ``network.restore_features`` (the ``demo`` config) the colour and depth features of
every history frame are first moved by a residual map of all of that frame's image features
(:meth:`HMPONet.restore`, zero at initialisation), which training pulls towards the features
of the same frame without the robot (``loss.restored_features``): the occlusion channels show
the map where the arm is. With ``network.occlusion_features = "restorer"`` only the map reads
the occlusion channels; the FC layer and the image pose read the restored colour and depth.
"""

from __future__ import annotations

import torch
from torch import nn

from hmpo.models.config import BackboneConfig, NetworkConfig
from hmpo.models.pose import (
    fill_unseen,
    follow_body,
    last_seen,
    latest_measured_step,
    least_squares_line,
    observed_mask,
)
from hmpo.models.resnet import ResNet18, load_torchvision_weights
from hmpo.models.variants import OCCLUSION_CHANNELS, SCENE_CHANNELS, Variant

_IMAGENET_MEAN = (0.485, 0.456, 0.406)
_IMAGENET_STD = (0.229, 0.224, 0.225)
# Depth in metres mapped to roughly unit range; the occlusion background (10 m)
# stays distinguishable from the far wall.
_DEPTH_CENTRE, _DEPTH_SCALE, _DEPTH_MAX = 3.0, 3.0, 10.0
# The pull towards the mean pose is 6 numbers of order 1; Adam moves a parameter by about
# the learning rate per step, so it is scaled to reach its value within a few epochs.
_PULL_SCALE = 20.0
# The velocity share: a horizon of k history steps wants at most k (undamped motion; the
# demo's 0.5-3 s are 2.5-15 steps), reached by the same few epochs.
_VELOCITY_SCALE = 20.0
# The hidden-joint blend: one share per staleness of 1.._BLEND_SLOTS history steps (longer
# ones share the last) and one for joints never measured; shares of order 0.5, reached within
# a few hundred steps.
_BLEND_SLOTS = 8
_BLEND_SCALE = 5.0
# The channels the robot is drawn into, whose features the restoration map corrects (the
# occlusion channels show the robot alone: nothing to see through there).
RESTORED_CHANNELS = SCENE_CHANNELS
# The image pose's crop inputs: the window's centre ray (2), its side and 1 / side (depth ~
# person size / side).
_CROP_INPUTS = 4


class ImageEncoder(nn.Module):
    """Normalisation for one image channel, then a ResNet-18 to a feature vector."""

    def __init__(self, channel: str, width: int, features: int) -> None:
        super().__init__()
        self.channel = channel
        self.is_depth = channel.endswith("depth")
        self.backbone = ResNet18(width=width, num_classes=features)
        self.register_buffer("mean", torch.tensor(_IMAGENET_MEAN).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor(_IMAGENET_STD).view(1, 3, 1, 1))

    def preprocess(self, x: torch.Tensor) -> torch.Tensor:
        if self.is_depth:
            # One depth plane repeated into the three inputs an ImageNet backbone expects.
            x = (x.clamp(0.0, _DEPTH_MAX) - _DEPTH_CENTRE) / _DEPTH_SCALE
            return x.expand(-1, 3, -1, -1)
        return (x - self.mean) / self.std

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        """(B, H, c, S, S) -> (B, H, F)."""
        b, h = frames.shape[:2]
        flat = frames.reshape(b * h, *frames.shape[2:]).float()
        x = self.preprocess(flat)
        if not torch.is_grad_enabled():
            # Channels-last input takes oneDNN's faster convolutions (1.5-2x on this CPU);
            # inference only: its backward aborted the process in torch 2.13 on CPU.
            x = x.contiguous(memory_format=torch.channels_last)
        return self.backbone(x).view(b, h, -1)


class PerHorizonLinear(nn.Module):
    """K independent linear maps from one input to K outputs (no weights shared across K)."""

    def __init__(self, cin: int, k: int, cout: int, zero_init: bool = False) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.empty(k, cin, cout))
        self.bias = nn.Parameter(torch.zeros(k, cout))
        if zero_init:
            nn.init.zeros_(self.weight)
        else:
            nn.init.uniform_(self.weight, -(cin**-0.5), cin**-0.5)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, cin) -> (B, K, cout)."""
        return torch.einsum("bi,kio->bko", x, self.weight) + self.bias


class HMPONet(nn.Module):
    """The section 4.1 network for one :class:`~hmpo.models.variants.Variant`."""

    def __init__(
        self,
        variant: Variant,
        n_joints: int,
        n_classes: int,
        n_horizons: int = 6,
        backbone: BackboneConfig | None = None,
        network: NetworkConfig | None = None,
    ) -> None:
        super().__init__()
        backbone = backbone or BackboneConfig()
        network = network or NetworkConfig()
        self.variant = variant
        self.n_joints, self.n_classes, self.n_horizons = n_joints, n_classes, n_horizons
        self.backbone_trainable = backbone.is_trainable()
        self.encoders = nn.ModuleDict(
            {c: ImageEncoder(c, backbone.width, backbone.features) for c in variant.image_channels}
        )
        for enc in self.encoders.values():
            if backbone.weights:
                load_torchvision_weights(enc.backbone, backbone.weights)
            enc.requires_grad_(self.backbone_trainable)
        n_feat = backbone.features
        self.uses_crop_window = bool(network.crop_window and self.encoders)
        self.uses_image_pose = bool(network.image_pose and self.encoders)
        if network.skeleton_input not in ("zeroed", "relative"):
            raise ValueError(
                f"network.skeleton_input must be 'zeroed' or 'relative', "
                f"not {network.skeleton_input!r}"
            )
        self.skeleton_encoding = network.skeleton_input
        skeleton_dim = 3 * n_joints + (n_joints + 3 if self.skeleton_encoding == "relative" else 0)
        self.restored_channels = (
            tuple(c for c in self.encoders if c in RESTORED_CHANNELS)
            if network.restore_features
            else ()
        )
        if network.occlusion_features not in ("network", "restorer"):
            raise ValueError(
                "network.occlusion_features must be 'network' or 'restorer', "
                f"not {network.occlusion_features!r}"
            )
        if network.occlusion_features == "restorer" and not self.restored_channels:
            raise ValueError(
                "network.occlusion_features = 'restorer' needs network.restore_features"
            )
        # The channels whose features the FC layer and the image pose read (after the
        # restoration map, which reads them all).
        self.read_channels = tuple(
            c
            for c in self.encoders
            if network.occlusion_features == "network" or c not in OCCLUSION_CHANNELS
        )
        n_read = n_feat * len(self.read_channels)
        in_dim = (
            n_read
            + (skeleton_dim if variant.uses_skeleton else 0)
            + (3 if self.uses_crop_window else 0)
        )
        # Standardisation of frozen features, fitted on the training split (identity otherwise).
        self.register_buffer("feature_mean", torch.zeros(len(self.encoders), n_feat))
        self.register_buffer("feature_std", torch.ones(len(self.encoders), n_feat))
        self.register_buffer("mean_pose", torch.zeros(n_joints, 3))
        self.register_buffer("mean_future", torch.zeros(n_horizons, n_joints, 3))
        # Image pose: the training mean of each joint's (offset u, offset v) in crop sides and
        # depth (m), and a zero-initialised linear reading of the current frame.
        self.register_buffer("crop_pose", torch.zeros(n_joints, 3))
        self.pose_head = (
            nn.Linear(n_read + _CROP_INPUTS, 3 * n_joints) if self.uses_image_pose else None
        )
        if self.pose_head is not None:
            nn.init.zeros_(self.pose_head.weight)
            nn.init.zeros_(self.pose_head.bias)
        self.restorer = None
        if self.restored_channels:
            last = nn.Linear(network.fc, n_feat * len(self.restored_channels))
            # Zero at initialisation: the untrained map passes the features through.
            nn.init.zeros_(last.weight)
            nn.init.zeros_(last.bias)
            self.restorer = nn.Sequential(
                nn.Linear(n_feat * len(self.encoders), network.fc), nn.ReLU(inplace=True), last
            )
        self.fc = nn.Sequential(
            nn.Linear(in_dim, network.fc), nn.ReLU(inplace=True), nn.Dropout(network.dropout)
        )
        self.lstm = nn.LSTM(
            network.fc,
            network.lstm_hidden,
            num_layers=network.lstm_layers,
            batch_first=True,
            dropout=network.dropout if network.lstm_layers > 1 else 0.0,
        )
        hid = network.lstm_hidden
        self.dropout = nn.Dropout(network.dropout)
        self.action_head = nn.Linear(hid, n_classes)
        self.joint_head = PerHorizonLinear(hid, n_horizons, 3 * n_joints, zero_init=True)
        # Only variants with a pose to start from use it (an unused parameter would stall DDP).
        has_pose = variant.uses_skeleton or self.uses_image_pose
        self.prior_pull = nn.Parameter(torch.zeros(n_horizons)) if has_pose else None
        self.velocity_share = (
            nn.Parameter(torch.zeros(n_horizons))
            if network.velocity_reference and variant.uses_skeleton
            else None
        )
        self.occlusion_head = PerHorizonLinear(hid, n_horizons, n_joints)
        self.confidence_head = nn.Linear(hid, 1)
        # Per staleness 1..H (H: never measured in the history), the image pose's share in a
        # joint not measured now; learnt as an offset from the initial 0 (stale) / 1 (never).
        self.hidden_blend = (
            nn.Parameter(torch.zeros(_BLEND_SLOTS + 1))
            if network.blend_hidden_joints and variant.uses_skeleton and self.uses_image_pose
            else None
        )

    def train(self, mode: bool = True) -> HMPONet:
        super().train(mode)
        if not self.backbone_trainable:
            # Frozen backbones keep their BatchNorm statistics whatever the mode.
            for enc in self.encoders.values():
                enc.eval()
        return self

    def set_pose_prior(self, mean_pose: torch.Tensor, mean_future: torch.Tensor) -> None:
        self.mean_pose.copy_(mean_pose)
        self.mean_future.copy_(mean_future)

    def set_crop_pose_prior(self, crop_pose: torch.Tensor) -> None:
        """(J, 3) training mean of each joint's crop offsets (u, v in crop sides) and depth."""
        self.crop_pose.copy_(crop_pose)

    def set_feature_norm(self, channel: str, mean: torch.Tensor, std: torch.Tensor) -> None:
        i = list(self.encoders).index(channel)
        self.feature_mean[i].copy_(mean)
        self.feature_std[i].copy_(std.clamp(min=1e-6))

    def standardised(self, channel: str, features: torch.Tensor) -> torch.Tensor:
        """``features`` (..., F) of ``channel`` standardised as the network reads them."""
        i = list(self.encoders).index(channel)
        return (features.float() - self.feature_mean[i]) / self.feature_std[i]

    def encode(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """(B, H, F) features per image channel, from cached ``features_<channel>`` if present."""
        out = {}
        for c, enc in self.encoders.items():
            cached = batch.get(f"features_{c}")
            out[c] = cached.float() if cached is not None else enc(batch[c])
        return out

    def restore(self, parts: list[torch.Tensor]) -> tuple[list[torch.Tensor], torch.Tensor]:
        """The standardised ``parts`` (one (B, H, F) per encoder) with the colour and depth
        features moved by the restoration map of all of the frame's features, and those
        restored features (B, H, R, F) in :attr:`restored_channels` order."""
        b, h, f = parts[0].shape
        delta = self.restorer(torch.cat(parts, dim=-1)).view(b, h, -1, f)
        names = list(self.encoders)
        out = list(parts)
        for r, c in enumerate(self.restored_channels):
            i = names.index(c)
            out[i] = parts[i] + delta[:, :, r]
        restored = torch.stack([out[names.index(c)] for c in self.restored_channels], dim=2)
        return out, restored

    def image_pose(self, parts: list[torch.Tensor], window: torch.Tensor) -> torch.Tensor:
        """(B, J, 3) current pose read off the current frame's standardised features
        (``parts``, each (B, H, F)) and its crop ``window`` (B, 3), through the camera."""
        centre, side = window[:, None, :2], window[:, None, 2:3].clamp(min=1e-3)
        x = torch.cat([p[:, -1] for p in parts] + [window, 1.0 / side[:, 0]], dim=-1)
        crop = self.crop_pose + self.pose_head(x).view(-1, self.n_joints, 3)
        depth = crop[..., 2:3]
        ray = centre + side * crop[..., :2]
        return torch.cat([ray * depth, depth], dim=-1)

    def current_pose(
        self, batch: dict[str, torch.Tensor], image: torch.Tensor | None
    ) -> torch.Tensor | None:
        """(B, J, 3) the pose the prediction starts from, None without one: skeleton variants
        the last measured position of each joint, moved with the body when it is stale
        (:func:`hmpo.models.pose.follow_body`; never measured: the ``image`` pose of
        :meth:`image_pose`, else the mean pose placed on the seen joints); image variants the
        image pose."""
        if not self.variant.uses_skeleton:
            return image
        skel = batch["skeleton"].float()
        obs = observed_mask(skel, batch.get("skeleton_visible"), batch.get("history_pad"))
        pos, seen = last_seen(skel, obs)
        pos = follow_body(pos, skel, obs)
        if image is None:
            return fill_unseen(pos, seen, self.mean_pose)
        if self.hidden_blend is None:
            # A joint the history never measured (the arm hides it): where the images put it.
            return torch.where(seen[..., None], pos, image)
        return self.blend_hidden(fill_unseen(pos, seen, self.mean_pose), image, obs, seen)

    def blend_hidden(
        self, skeleton: torch.Tensor, image: torch.Tensor, obs: torch.Tensor, seen: torch.Tensor
    ) -> torch.Tensor:
        """(B, J, 3) joints measured now from ``skeleton``; the others at a learned share,
        per staleness, of the way from the skeleton's estimate to the ``image`` pose (two
        independent guesses of a joint the arm hides; at initialisation: the skeleton's for
        a joint measured earlier in the history, the image's for one never measured)."""
        h = obs.shape[1]
        latest = latest_measured_step(obs)
        stale = (h - 1 - latest).clamp(1, _BLEND_SLOTS) - 1
        slot = torch.where(seen, stale, torch.full_like(stale, _BLEND_SLOTS))
        share = (~seen).to(skeleton.dtype) + _BLEND_SCALE * self.hidden_blend[slot]
        share = torch.where(latest == h - 1, torch.zeros_like(share), share)
        return skeleton + share[..., None] * (image - skeleton)

    def reference(
        self,
        current: torch.Tensor | None,
        b: int,
        velocity: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """(B, K, J, 3) pose the joint head's offsets are added to; ``velocity`` (B, J, 3)
        per history step, used with ``network.velocity_reference``."""
        if current is None:
            return self.mean_future.expand(b, -1, -1, -1)
        pos = current[:, None]
        # A learned pull towards the mean future pose per horizon (0 at initialisation).
        pull = _PULL_SCALE * self.prior_pull.view(1, -1, 1, 1)
        ref = pos + pull * (self.mean_future[None] - pos)
        if self.velocity_share is not None and velocity is not None:
            ref = ref + _VELOCITY_SCALE * self.velocity_share.view(1, -1, 1, 1) * velocity[:, None]
        return ref

    def joint_velocity(self, batch: dict[str, torch.Tensor]) -> torch.Tensor | None:
        """(B, J, 3) each joint's measured velocity per history step (zero for a joint
        measured fewer than twice), None without ``network.velocity_reference``."""
        if self.velocity_share is None:
            return None
        skel = batch["skeleton"].float()
        obs = observed_mask(skel, batch.get("skeleton_visible"), batch.get("history_pad"))
        return least_squares_line(skel, obs)[1]

    def skeleton_input(self, batch: dict[str, torch.Tensor], current: torch.Tensor) -> torch.Tensor:
        """(B, H, n) the skeleton channel as the FC layer reads it.

        ``network.skeleton_input`` ``"zeroed"``: the Dataset's skeleton as is (the paper's
        input: hidden joints at 0, a position 3 m from where the person is). ``"relative"``:
        each measured joint relative to its place in the current pose, hidden ones at 0 (no
        offset: the same as "where it is now"), the measured mask, and the current pose's
        centroid (where the person stands).
        """
        skel = batch["skeleton"].float()
        if self.skeleton_encoding == "zeroed":
            return skel.flatten(2)
        obs = observed_mask(skel, batch.get("skeleton_visible"), batch.get("history_pad"))
        rel = torch.where(obs[..., None], skel - current[:, None], torch.zeros_like(skel))
        h = skel.shape[1]
        centroid = current.mean(1)[:, None].expand(-1, h, -1)
        return torch.cat([rel.flatten(2), obs.to(skel.dtype), centroid], dim=-1)

    def forward(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        feats = self.encode(batch)
        parts = [self.standardised(c, feats[c]) for c in self.encoders]
        extra = {}
        if self.restorer is not None:
            parts, extra["restored_features"] = self.restore(parts)
        names = list(self.encoders)
        parts = [parts[names.index(c)] for c in self.read_channels]
        image = (
            self.image_pose(parts, batch["crop_window"].float()[:, -1])
            if self.uses_image_pose
            else None
        )
        current = self.current_pose(batch, image)
        if self.variant.uses_skeleton:
            parts.append(self.skeleton_input(batch, current))
        if self.uses_crop_window:
            parts.append(batch["crop_window"].float())  # (B, H, 3): one window per frame
        x = torch.cat(parts, dim=-1)
        pad = batch.get("history_pad")
        if pad is not None:
            x = x * (~pad.bool())[..., None]
        seq, _ = self.lstm(self.fc(x))
        state = self.dropout(seq[:, -1])
        b = state.shape[0]
        offsets = self.joint_head(state).view(b, self.n_horizons, self.n_joints, 3)
        occlusion_logits = self.occlusion_head(state)
        out = extra if image is None else {**extra, "current_joints": image}
        return {
            **out,
            "action_logits": self.action_head(state),
            "joints": self.reference(current, b, self.joint_velocity(batch)) + offsets,
            "occlusion_logits": occlusion_logits,
            "occlusion": torch.sigmoid(occlusion_logits),
            "confidence_logit": self.confidence_head(state).squeeze(-1),
        }
