"""Skeleton tracking + Extended Kalman Filter with linear motion of joint angles.

The paper's tracking baseline: the tracked joints of the history are filtered
by an EKF whose motion model is linear in the joint angles, then the state is
run forward to each horizon.

Model (see :mod:`hmpo.models.baselines.bone_tree`):

* state ``x = [r, theta, phi, r', theta', phi']``: root position, two direction
  angles per bone and their rates (``6 + 4 * n_bones`` numbers);
* motion: constant velocity, ``x_{k+1} = F x_k``, with white-noise acceleration
  (``root_acc_std`` m/s^2, ``angle_acc_std`` rad/s^2);
* measurement: the 3D positions of the measured joints, ``z = FK(x) + v`` with
  ``v ~ N(0, measurement_std^2)``; FK is nonlinear in the angles, hence the
  EKF (analytic Jacobian);
* bone lengths are fixed per track: the median measured length in the history
  (a bone never measured takes the mean pose's length);
* hidden or missing joints are not measured: their rows of the measurement
  are dropped, so a fully hidden frame is a predict-only step, as a tracker
  would do under occlusion; padded frames before the sequence start are
  skipped and the track starts at the first frame with a measurement;
* ``iterations`` > 1 relinearises the measurement update about the new estimate
  (the iterated EKF); the default 1 is the classic EKF;
* initial state: angles and root from the first measurement of each bone
  (bones never measured: the mean pose's direction, with a large variance),
  rates zero with ``initial_velocity_std`` / ``initial_angle_rate_std``.

The forward run from the last filtered state to each horizon is the paper's constant
rates by default; ``decay_s`` lets the rates relax to rest with that time constant
(:func:`hmpo.models.baselines.extrapolation.rate_integral`), the tuned EKF's motion model
(:mod:`hmpo.models.baselines.tuning`); :meth:`JointAngleEKF.predict_decays` gives several
decays from one filter run.

A skeleton translating is predicted exactly in the limit of small measurement
noise; a bone turning at a constant rate in the plane of its basis is too with
the iterated update (the classic EKF keeps a linearisation error of a few mm).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from hmpo.models.baselines.bone_tree import (
    SkeletonTree,
    bone_basis,
    directions,
    forward_kinematics,
)
from hmpo.models.baselines.extrapolation import rate_integral
from hmpo.models.config import EKFConfig
from hmpo.models.pose import fill_unseen, last_seen, observed_mask

_DEFAULT_BONE_LENGTH = 0.25
_ANGLE_STD_SEEN_FIRST = 0.05
_ANGLE_STD_SEEN_LATER = 0.5
_ANGLE_STD_UNSEEN = 1.0
_ROOT_STD = 0.05


class JointAngleEKF:
    """Batched EKF over skeleton histories; :meth:`predict` gives future joints."""

    def __init__(
        self,
        tree: SkeletonTree,
        dt: float,
        config: EKFConfig | None = None,
        chunk: int = 256,
    ) -> None:
        self.tree = tree
        self.dt = float(dt)
        self.config = config or EKFConfig()
        self.chunk = int(chunk)
        nb = tree.n_bones
        self.n_pos = 3 + 2 * nb
        self.n_state = 2 * self.n_pos

    # -- motion model ------------------------------------------------------

    def _transition(self) -> tuple[torch.Tensor, torch.Tensor]:
        n, dt, c = self.n_pos, self.dt, self.config
        eye = torch.eye(n, dtype=torch.float64)
        f = torch.eye(2 * n, dtype=torch.float64)
        f[:n, n:] = dt * eye
        q = torch.full((n,), c.angle_acc_std**2, dtype=torch.float64)
        q[:3] = c.root_acc_std**2
        qd = torch.diag(q)
        big_q = torch.zeros(2 * n, 2 * n, dtype=torch.float64)
        big_q[:n, :n] = qd * dt**3 / 3
        big_q[:n, n:] = qd * dt**2 / 2
        big_q[n:, :n] = qd * dt**2 / 2
        big_q[n:, n:] = qd * dt
        return f, big_q

    # -- measurement model -------------------------------------------------

    def _measure(
        self, x: torch.Tensor, lengths: torch.Tensor, basis: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """h(x) (B, J, 3) and its Jacobian (B, 3J, n_state)."""
        nb, b = self.tree.n_bones, x.shape[0]
        root, theta, phi = x[:, :3], x[:, 3 : 3 + nb], x[:, 3 + nb : 3 + 2 * nb]
        u, du_t, du_p = directions(theta, phi, basis)
        anc = self.tree.ancestors.to(x)
        pos = root[:, None] + torch.einsum("jk,bkd->bjd", anc, lengths[..., None] * u)
        j = self.tree.n_joints
        jac = x.new_zeros(b, j, 3, self.n_state)
        jac[:, :, :, :3] = torch.eye(3, dtype=x.dtype)
        jac[:, :, :, 3 : 3 + nb] = torch.einsum("jk,bkd->bjdk", anc, lengths[..., None] * du_t)
        jac[:, :, :, 3 + nb : 3 + 2 * nb] = torch.einsum(
            "jk,bkd->bjdk", anc, lengths[..., None] * du_p
        )
        return pos, jac.reshape(b, 3 * j, self.n_state)

    # -- initialisation ----------------------------------------------------

    def _initialise(
        self, skel: torch.Tensor, obs: torch.Tensor, mean_pose: torch.Tensor | None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        tree, c = self.tree, self.config
        b, h = skel.shape[:2]
        nb = tree.n_bones
        parents = [p for p, _ in tree.bones]
        children = [ch for _, ch in tree.bones]
        vec = tree.bone_vectors(skel)  # (B, H, nb, 3)
        both = obs[:, :, parents] & obs[:, :, children]  # (B, H, nb)
        length = vec.norm(dim=-1).masked_fill(~both, float("nan"))
        lengths = length.nanmedian(dim=1).values
        if mean_pose is not None:
            prior_vec = tree.bone_vectors(mean_pose.to(skel))[None].expand(b, -1, -1)
            prior_len = prior_vec.norm(dim=-1)
        else:
            prior_vec = skel.new_zeros(b, nb, 3)
            prior_vec[..., 1] = 1.0  # hanging down (y down in the optical frame)
            prior_len = torch.full_like(lengths, _DEFAULT_BONE_LENGTH)
        lengths = torch.where(torch.isnan(lengths), prior_len, lengths).clamp(min=1e-3)

        steps = torch.arange(h, device=skel.device).view(1, h, 1)
        first_bone = torch.where(both, steps, torch.full_like(steps, h)).amin(dim=1)  # (B, nb)
        any_frame = obs.any(-1)
        start = torch.where(any_frame, steps[..., 0], torch.full_like(steps[..., 0], h)).amin(1)
        seen_bone = first_bone < h
        idx = first_bone.clamp(max=h - 1)[:, None, :, None].expand(-1, 1, -1, 3)
        first_dir = vec.gather(1, idx).squeeze(1)
        d0 = torch.where(seen_bone[..., None], first_dir, prior_vec)
        d0 = torch.where(d0.norm(dim=-1, keepdim=True) > 1e-9, d0, prior_vec)
        basis = bone_basis(d0)

        zero = skel.new_zeros(b, nb)
        offsets = forward_kinematics(tree, skel.new_zeros(b, 3), zero, zero, lengths, basis)
        s_idx = start.clamp(max=h - 1)
        frame0 = skel[torch.arange(b), s_idx]  # (B, J, 3)
        m0 = obs[torch.arange(b), s_idx].to(skel)[..., None]
        root = ((frame0 - offsets) * m0).sum(1) / m0.sum(1).clamp(min=1.0)

        x = skel.new_zeros(b, self.n_state)
        x[:, :3] = root
        angle_std = torch.where(
            first_bone == start[:, None],
            torch.full_like(zero, _ANGLE_STD_SEEN_FIRST),
            torch.where(
                seen_bone,
                torch.full_like(zero, _ANGLE_STD_SEEN_LATER),
                torch.full_like(zero, _ANGLE_STD_UNSEEN),
            ),
        )
        var = torch.cat(
            [
                torch.full((b, 3), _ROOT_STD**2, dtype=skel.dtype),
                angle_std**2,
                angle_std**2,
                torch.full((b, 3), c.initial_velocity_std**2, dtype=skel.dtype),
                torch.full((b, 2 * nb), c.initial_angle_rate_std**2, dtype=skel.dtype),
            ],
            dim=1,
        )
        return x, torch.diag_embed(var), lengths, basis, start

    # -- filter ------------------------------------------------------------

    def filter(
        self,
        skeleton: torch.Tensor,
        visible: torch.Tensor | None = None,
        history_pad: torch.Tensor | None = None,
        mean_pose: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Run over one chunk of histories; returns state, covariance, lengths, basis, start."""
        skel = skeleton.double()
        obs = observed_mask(skel, visible, history_pad)
        x, p, lengths, basis, start = self._initialise(skel, obs, mean_pose)
        f, q = self._transition()
        r = self.config.measurement_std**2
        eye_n = torch.eye(self.n_state, dtype=skel.dtype)
        for i in range(skel.shape[1]):
            moving = (start < i)[:, None]
            x_pred = torch.where(moving, x @ f.T, x)
            p_pred = torch.where(moving[..., None], f @ p @ f.T + q, p)
            m = obs[:, i].repeat_interleave(3, dim=1).to(skel)  # (B, 3J)
            x_new = x_pred
            for _ in range(max(1, int(self.config.iterations))):
                # Gauss-Newton relinearisation about the latest estimate (one pass: the EKF).
                pos, jac = self._measure(x_new, lengths, basis)
                jac = jac * m[..., None]
                resid = (skel[:, i] - pos).reshape(x.shape[0], -1) * m
                resid = resid + (jac @ (x_new - x_pred)[..., None]).squeeze(-1)
                pht = p_pred @ jac.transpose(1, 2)
                s = jac @ pht + r * torch.eye(jac.shape[1], dtype=skel.dtype)
                gain = torch.linalg.solve(s, pht.transpose(1, 2)).transpose(1, 2)
                x_new = x_pred + (gain @ resid[..., None]).squeeze(-1)
            ikh = eye_n - gain @ jac
            p_new = ikh @ p_pred @ ikh.transpose(1, 2) + r * gain @ gain.transpose(1, 2)
            active = (start <= i)[:, None]
            x = torch.where(active, x_new, x)
            p = torch.where(active[..., None], p_new, p)
        return x, p, lengths, basis, start

    def predict(
        self,
        skeleton: torch.Tensor,
        visible: torch.Tensor | None,
        history_pad: torch.Tensor | None,
        horizons: Sequence[float],
        mean_pose: torch.Tensor | None = None,
        decay_s: float | None = None,
    ) -> torch.Tensor:
        """(B, H, J, 3) tracked history -> (B, K, J, 3) future joints at ``horizons`` (s);
        ``decay_s``: the rates' time constant in the forward run (None: constant rates)."""
        decays = (decay_s,)
        return self.predict_decays(skeleton, visible, history_pad, horizons, decays, mean_pose)[0]

    def predict_decays(
        self,
        skeleton: torch.Tensor,
        visible: torch.Tensor | None,
        history_pad: torch.Tensor | None,
        horizons: Sequence[float],
        decays: Sequence[float | None],
        mean_pose: torch.Tensor | None = None,
    ) -> list[torch.Tensor]:
        """One filter run, one (B, K, J, 3) forward run per rate time constant of ``decays``."""
        out: list[list[torch.Tensor]] = [[] for _ in decays]
        for s in range(0, skeleton.shape[0], self.chunk):
            sl = slice(s, s + self.chunk)
            preds = self._predict_chunk(
                skeleton[sl],
                None if visible is None else visible[sl],
                None if history_pad is None else history_pad[sl],
                horizons,
                mean_pose,
                decays,
            )
            for o, p in zip(out, preds, strict=True):
                o.append(p)
        empty = skeleton.new_zeros(0, len(horizons), *skeleton.shape[2:]).double()
        return [torch.cat(o) if o else empty for o in out]

    def _predict_chunk(
        self, skeleton, visible, history_pad, horizons, mean_pose, decays
    ) -> list[torch.Tensor]:
        x, _, lengths, basis, start = self.filter(skeleton, visible, history_pad, mean_pose)
        n, nb, h = self.n_pos, self.tree.n_bones, skeleton.shape[1]
        # Histories without a single measurement have no track: the mean pose (or zeros).
        no_track = start >= h
        fallback = None
        if no_track.any():
            skel = skeleton.double()
            pos, seen = last_seen(skel, observed_mask(skel, visible, history_pad))
            mp = None if mean_pose is None else mean_pose.double()
            fallback = fill_unseen(pos, seen, mp)
        preds = []
        for decay_s in decays:
            out = []
            for travel in rate_integral(horizons, decay_s, x).tolist():
                xt = x[:, :n] + travel * x[:, n:]
                out.append(
                    forward_kinematics(
                        self.tree, xt[:, :3], xt[:, 3 : 3 + nb], xt[:, 3 + nb :], lengths, basis
                    )
                )
            pred = torch.stack(out, dim=1)
            if fallback is not None:
                pred = torch.where(
                    no_track[:, None, None, None], fallback[:, None].expand_as(pred), pred
                )
            preds.append(pred)
        return preds
