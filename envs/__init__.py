"""Gymnasium environments for manual-guided sequential part assembly, and reference agents.

Importing this package registers the env ids (Gymnasium 1.x has no entry-point discovery)::

    import gymnasium as gym
    import envs

    env = gym.make("assembly_sim/ManualAssembly-v1", category="table", seeds=(0, 50))

- ``assembly_sim/ManualAssembly-v1``: the manual's order is given; the action is the part's pose.
- ``assembly_sim/ManualAssemblyOrder-v1``: the agent also picks which remaining part to place.

Only the latest version of each id is registered, as Gymnasium does when a version's behaviour
is gone: ``gym.make`` of an older one (``-v0``, before the physics judge) raises
``gymnasium.error.DeprecatedEnv`` naming the current id.

The package imports no torch (agents work from prediction files).
"""

from __future__ import annotations

import gymnasium as gym

from envs.manual_assembly import ManualAssemblyEnv, ManualAssemblyOrderEnv

ORDER_GIVEN_ID = "assembly_sim/ManualAssembly-v1"
ORDER_CHOSEN_ID = "assembly_sim/ManualAssemblyOrder-v1"
ENV_IDS = (ORDER_GIVEN_ID, ORDER_CHOSEN_ID)

for _id, _entry in (
    (ORDER_GIVEN_ID, "envs.manual_assembly:ManualAssemblyEnv"),
    (ORDER_CHOSEN_ID, "envs.manual_assembly:ManualAssemblyOrderEnv"),
):
    if _id not in gym.registry:
        # Episodes end when every part is placed, so no TimeLimit is needed.
        gym.register(id=_id, entry_point=_entry, nondeterministic=False)

__all__ = ["ENV_IDS", "ORDER_CHOSEN_ID", "ORDER_GIVEN_ID", "ManualAssemblyEnv", "ManualAssemblyOrderEnv"]
