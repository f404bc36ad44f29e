"""Register every built-in scenario as ``BearingSlam/<Name>-v0`` (and ``BearingSlam/Custom-v0``).

Gymnasium 1.x has no plugin entry points: ids exist once this module has run, which
importing :mod:`envs` (or ``gym.make("envs:BearingSlam/Office-v0")``) does. Registration
is idempotent. ``BearingSlam/Custom-v0`` takes ``scenario=`` (a TOML path or a
``Scenario``) and truncates at that scenario's ``max_episode_steps`` itself.
"""

from __future__ import annotations

import gymnasium as gym

from scenarios.schema import BUILTIN_NAMES, builtin_scenario

ENTRY_POINT = "envs.bearing_slam_env:BearingSlamEnv"
NAMESPACE = "BearingSlam"
CUSTOM_ID = f"{NAMESPACE}/Custom-v0"


def env_id(name: str) -> str:
    """The registered id of a built-in scenario name, e.g. ``BearingSlam/Office-v0``."""
    return f"{NAMESPACE}/{name}-v0"


def registered_ids() -> tuple[str, ...]:
    """Ids of every built-in scenario, in :data:`scenarios.schema.BUILTIN_NAMES` order."""
    return tuple(env_id(name) for name in BUILTIN_NAMES)


def register_envs() -> None:
    """Register the built-ins and ``Custom-v0``; ids already registered are left alone."""
    for name in BUILTIN_NAMES:
        if env_id(name) not in gym.registry:
            gym.register(
                id=env_id(name),
                entry_point=ENTRY_POINT,
                kwargs={"scenario": name},
                max_episode_steps=builtin_scenario(name).max_episode_steps,
            )
    if CUSTOM_ID not in gym.registry:
        gym.register(id=CUSTOM_ID, entry_point=ENTRY_POINT)
