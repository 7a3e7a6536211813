"""Wrappers for RL libraries.

The envs' observations keep their structure (``part_points`` is ``(M, K, 3)``, ``placed_poses``
``(M, 7)``), which Gymnasium's checker accepts and Stable-Baselines3's ``MultiInputPolicy`` flattens
itself. SB3's own env checker, however, takes any 3-D box for an image and warns about 2-D
ones; :class:`FlattenVectors` reshapes every non-image box entry to 1-D so it passes cleanly.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces


def _is_image(space: spaces.Space) -> bool:
    return isinstance(space, spaces.Box) and space.dtype == np.uint8 and len(space.shape) == 3


class FlattenVectors(gym.ObservationWrapper):
    """Reshape each non-image ``Box`` entry of a ``Dict`` observation to 1-D (images untouched)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        if not isinstance(env.observation_space, spaces.Dict):
            raise TypeError("FlattenVectors expects a Dict observation space")
        self._flat = [
            k
            for k, s in env.observation_space.items()
            if isinstance(s, spaces.Box) and len(s.shape) > 1 and not _is_image(s)
        ]
        entries = dict(env.observation_space.spaces)
        for k in self._flat:
            s = entries[k]
            entries[k] = spaces.Box(s.low.reshape(-1), s.high.reshape(-1), dtype=s.dtype)
        self.observation_space = spaces.Dict(entries)

    def observation(self, observation: dict) -> dict:
        """The same observation with the multi-dimensional vector entries flattened (fresh arrays)."""
        out = dict(observation)
        for k in self._flat:
            out[k] = np.asarray(observation[k]).reshape(-1).copy()
        return out
