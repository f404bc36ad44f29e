"""Register every built-in scenario as ``BearingSlam/<Name>-v0`` (and ``BearingSlam/Custom-v0``).

Gymnasium 1.x has no plugin entry points: ids exist once this module has run, which
importing :mod:`envs` (or ``gym.make("envs:BearingSlam/Office-v0")``) does. Registration
is idempotent. A built-in id fixes its scenario (and its time limit): passing
``scenario=`` to it raises. ``BearingSlam/Custom-v0`` takes ``scenario=`` (a name, a TOML
path or a ``Scenario``) and truncates at that scenario's ``max_episode_steps`` itself.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from envs.bearing_slam_env import BearingSlamEnv
from scenarios.schema import BUILTIN_NAMES, builtin_scenario

BUILTIN_ENTRY_POINT = "envs.registration:make_builtin"
CUSTOM_ENTRY_POINT = "envs.registration:make_custom"
NAMESPACE = "BearingSlam"
CUSTOM_ID = f"{NAMESPACE}/Custom-v0"


def env_id(name: str) -> str:
    """The registered id of a built-in scenario name, e.g. ``BearingSlam/Office-v0``."""
    return f"{NAMESPACE}/{name}-v0"


def registered_ids() -> tuple[str, ...]:
    """Ids of every built-in scenario, in :data:`scenarios.schema.BUILTIN_NAMES` order."""
    return tuple(env_id(name) for name in BUILTIN_NAMES)


def make_builtin(builtin: str, **kwargs: Any) -> gym.Env:
    """The entry point of ``BearingSlam/<builtin>-v0``: ``BearingSlamEnv(builtin, **kwargs)``.

    Raises:
        ValueError: ``kwargs`` has ``scenario``; the id would otherwise run another world
            under this one's name and time limit.
    """
    if "scenario" in kwargs:
        raise ValueError(
            f"{env_id(builtin)} is the {builtin} scenario and takes no scenario= "
            f"(got {kwargs['scenario']!r}); use gym.make({CUSTOM_ID!r}, scenario=...)"
        )
    return BearingSlamEnv(builtin, **kwargs)


def make_custom(**kwargs: Any) -> gym.Env:
    """The entry point of ``BearingSlam/Custom-v0``: ``BearingSlamEnv(**kwargs)``.

    Raises:
        TypeError: ``kwargs`` has no ``scenario``.
    """
    if "scenario" not in kwargs:
        raise TypeError(
            f"{CUSTOM_ID} needs scenario=: a scenario name (e.g. 'Office-images-x8'), "
            f"a .toml path or a Scenario"
        )
    return BearingSlamEnv(**kwargs)


# gym.make reads the render modes off the entry point, to wrap "human" in HumanRendering
# and "rgb_array_list" in RenderCollection as it would for the class itself.
make_builtin.metadata = make_custom.metadata = BearingSlamEnv.metadata  # type: ignore[attr-defined]


def register_envs() -> None:
    """Register the built-ins and ``Custom-v0``; ids already registered are left alone.

    The ids are registered with ``disable_env_checker=True``: ``gym.make`` does not wrap
    the env in Gymnasium's ``PassiveEnvChecker`` unless asked (``disable_env_checker=False``).
    The env passes ``gymnasium.utils.env_checker.check_env`` (tests/test_env_api.py), and
    the wrapper breaks on a reset that raised: it counts the failed call as its checked
    first reset, then fails the next ``step`` with "cannot unpack non-iterable NoneType"
    (Gymnasium 1.4.0), where the env had refused bad ``options`` with a clear error.
    """
    for name in BUILTIN_NAMES:
        if env_id(name) not in gym.registry:
            gym.register(
                id=env_id(name),
                entry_point=BUILTIN_ENTRY_POINT,
                kwargs={"builtin": name},
                max_episode_steps=builtin_scenario(name).max_episode_steps,
                disable_env_checker=True,
            )
    if CUSTOM_ID not in gym.registry:
        gym.register(id=CUSTOM_ID, entry_point=CUSTOM_ENTRY_POINT, disable_env_checker=True)
