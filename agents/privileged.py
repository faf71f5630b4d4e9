"""A critic that knows more than the actor (asymmetric actor-critic; issue 32).

On the line ids the return of every sample is spread ~50x more by the track ahead (which the policy does not
observe) than by the action (``python -m agents.studies learning-signal``): a value function of the observation cannot
predict that part, so it stays in every advantage.  During training only, the critic may see what no train
knows but the simulator does: the solver state ``[q, q']`` (``full_state``) and the ridden track profile ahead
of every car (``track_preview_points`` with no survey noise and no position error).  The actor sees only the
env's own observation, which is the first ``n_visible`` entries of the training observation (the extra keys
append their entries after every other one), so the trained policy runs on the plain env unchanged
(Pinto et al., "Asymmetric actor critic for image-based robot learning", RSS 2018).

* :func:`privileged_env_kwargs`: the training env's extra keywords;
* :class:`MaskedFlatten`: the actor's features, the visible entries (the others multiplied by 0);
* :func:`asymmetric_policy`: SB3's PPO / SAC policy class with the actor on :class:`MaskedFlatten`;
* :class:`VisibleModel`, :func:`visible_normalization`: the trained model and its observation statistics on the
  plain env's observation (the hidden entries padded with zeros, which the actor ignores).
"""

from __future__ import annotations

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

#: the critic's extra knowledge: the exact track this far ahead of every car's leading wheelset [m] in this many points
TRACK_DISTANCE = 100.0
TRACK_POINTS = 20


def privileged_env_kwargs(env_kwargs: dict) -> dict:
    """The training env's keywords: ``env_kwargs`` plus the solver state and the exact track ahead (module
    docstring); an env whose own observation has the (surveyed) track ahead keeps it, and gets the state only."""
    extra = {"full_state": True}
    if not env_kwargs.get("track_preview_points"):
        extra.update(track_preview_points=TRACK_POINTS, track_preview_distance=TRACK_DISTANCE,
                     track_preview_noise=0.0, track_preview_position_error=0.0)
    return {**env_kwargs, **extra}


class MaskedFlatten(BaseFeaturesExtractor):
    """The flat observation with every entry from ``n_visible`` on multiplied by 0 (the actor's features)."""

    def __init__(self, observation_space: spaces.Box, n_visible: int):
        n = int(np.prod(observation_space.shape))
        super().__init__(observation_space, n)
        if not 0 < n_visible <= n:
            raise ValueError(f"n_visible = {n_visible!r} is invalid: valid range is [1, {n}]")
        mask = th.zeros(n)
        mask[:n_visible] = 1.0
        self.register_buffer("mask", mask)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return th.flatten(observations, start_dim=1) * self.mask


def asymmetric_policy(algo: str):
    """The policy class of ``algo`` (``ppo``, ``sac``) whose actor reads :class:`MaskedFlatten` features of the
    first ``n_visible`` observation entries (a policy keyword) and whose critic reads the whole observation."""
    if algo == "ppo":
        from stable_baselines3.common.policies import ActorCriticPolicy

        class AsymmetricActorCriticPolicy(ActorCriticPolicy):
            def __init__(self, observation_space, action_space, lr_schedule, *, n_visible: int, **kwargs):
                self.n_visible = int(n_visible)
                super().__init__(observation_space, action_space, lr_schedule, share_features_extractor=False,
                                 **kwargs)
                self.pi_features_extractor = MaskedFlatten(observation_space, self.n_visible)

            def _get_constructor_parameters(self):
                data = super()._get_constructor_parameters()
                data.pop("share_features_extractor", None)
                return {**data, "n_visible": self.n_visible}

        return AsymmetricActorCriticPolicy
    if algo == "sac":
        from stable_baselines3.sac.policies import SACPolicy

        class AsymmetricSACPolicy(SACPolicy):
            def __init__(self, observation_space, action_space, lr_schedule, *, n_visible: int, **kwargs):
                self.n_visible = int(n_visible)
                super().__init__(observation_space, action_space, lr_schedule, share_features_extractor=False,
                                 **kwargs)

            def make_actor(self, features_extractor=None):
                return super().make_actor(MaskedFlatten(self.observation_space, self.n_visible))

            def _get_constructor_parameters(self):
                data = super()._get_constructor_parameters()
                data.pop("share_features_extractor", None)
                return {**data, "n_visible": self.n_visible}

        return AsymmetricSACPolicy
    raise ValueError(f"algo = {algo!r} is invalid for a privileged critic: valid values are ['ppo', 'sac']")


class VisibleModel:
    """``model`` (trained with a privileged critic) acting on the plain env's (normalised) observation, its first
    ``n_visible`` entries: the hidden entries are padded with zeros, which its actor ignores."""

    def __init__(self, model, n_visible: int):
        self.model = model
        box = model.observation_space
        self.n_total = int(box.shape[0])
        if not 0 < n_visible <= self.n_total:
            raise ValueError(f"n_visible = {n_visible!r} is invalid: valid range is [1, {self.n_total}]")
        self.observation_space = spaces.Box(box.low[:n_visible], box.high[:n_visible], dtype=box.dtype)
        self.action_space = model.action_space

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        x = np.asarray(observation, np.float32)
        pad = np.zeros(x.shape[:-1] + (self.n_total - x.shape[-1],), np.float32)
        return self.model.predict(np.concatenate([x, pad], axis=-1), state=state, episode_start=episode_start,
                                  deterministic=deterministic)


def visible_normalization(vecnorm, n_visible: int):
    """``vecnorm`` (SB3 VecNormalize or :mod:`agents.normalization`'s stats, or None) restricted to the first
    ``n_visible`` observation entries: an object with ``normalize_obs`` for the plain env's observation."""
    if vecnorm is None:
        return None
    return _Visible(vecnorm, int(n_visible))


class _Visible:
    def __init__(self, vecnorm, n_visible):
        self.vecnorm, self.n_visible = vecnorm, n_visible

    def normalize_obs(self, obs):
        x = np.asarray(obs, np.float32)
        pad = np.zeros(x.shape[:-1] + (self.vecnorm.obs_rms.mean.shape[-1] - x.shape[-1],), np.float32)
        return self.vecnorm.normalize_obs(np.concatenate([x, pad], axis=-1))[..., :self.n_visible]
