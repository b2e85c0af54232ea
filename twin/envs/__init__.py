"""twin.envs: gymnasium environments on gear-twin assets (needs the ``envs`` extra: gymnasium).

Importing this package registers ``GearTwin/Articulate-v0`` (``twin.envs.articulate.ArticulateEnv``), so
after ``import twin.envs``::

    env = gymnasium.make("GearTwin/Articulate-v0", asset="out/cabinet_door", joint=0, target="open",
                         render_mode="rgb_array", max_episode_steps=500)
    envs = gymnasium.make_vec("GearTwin/Articulate-v0", num_envs=4, asset="out/cabinet_door")

``twin.envs.opener.HandleOpener`` is a scripted policy that opens a joint by its handle. ``import twin``
does not import this package (it needs gymnasium, which the core does not).
"""
from __future__ import annotations

import gymnasium

from twin.envs.articulate import ArticulateEnv
from twin.envs.settings import EnvSettings, OpenerSettings

ENV_ID = "GearTwin/Articulate-v0"
"""The registered id."""
DEFAULT_MAX_STEPS = 500
"""Default time limit: 10 s at the 50 Hz controller."""

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="twin.envs.articulate:ArticulateEnv", max_episode_steps=DEFAULT_MAX_STEPS)

__all__ = ["ArticulateEnv", "EnvSettings", "OpenerSettings", "ENV_ID"]
