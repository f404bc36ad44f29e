"""Register every built-in scenario as ``BearingSlam/<Name>-v0`` (and ``BearingSlam/Custom-v0``).

Gymnasium 1.x has no plugin entry points: ids exist once this module has run, which
importing :mod:`envs` (or ``gym.make("envs:BearingSlam/Office-v0")``) does. Registration
is idempotent. A built-in id fixes its scenario (and its time limit): passing
``scenario=`` to it raises. ``BearingSlam/Custom-v0`` takes ``scenario=`` (a name, a TOML
path or a ``Scenario``) and truncates at that scenario's ``max_episode_steps`` itself.

Every id also has a vector entry point, :func:`make_vector`, which ``gym.make_vec``
uses unless told a ``vectorization_mode`` (or given ``wrappers=`` / ``vector_kwargs=``,
which Gymnasium then refuses): its sub-envs pad their ``visible_*`` info arrays
(``pad_visible=True``), the only layout a vector env can stack.
"""

from __future__ import annotations

import numbers
from functools import partial
from typing import Any

import gymnasium as gym

from envs.bearing_slam_env import BearingSlamEnv
from scenarios.schema import BUILTIN_NAMES, builtin_scenario

BUILTIN_ENTRY_POINT = "envs.registration:make_builtin"
CUSTOM_ENTRY_POINT = "envs.registration:make_custom"
# A string, not a callable: EnvSpec.to_json refuses a callable entry point.
VECTOR_ENTRY_POINT = "envs.registration:make_vector"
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


def make_vector(num_envs: int = 1, **kwargs: Any) -> gym.vector.SyncVectorEnv:
    """The vector entry point of every id: ``num_envs`` sub-envs made by ``gym.make(id,
    **kwargs)`` in a ``SyncVectorEnv``, with ``pad_visible=True`` unless ``kwargs`` says.
    The id is the built-in one of ``kwargs["builtin"]`` (its spec's own keyword, which
    ``gym.make_vec`` passes on), else ``Custom-v0``.

    Unpadded, the ``visible_*`` arrays change length from sub-env to sub-env, which the
    vector env's info stacking refuses ("could not broadcast") or, where a later sub-env
    sees a single landmark, fills by repeating it. (Gymnasium takes no ``wrappers=`` or
    ``vector_kwargs=`` on this path: with those, ask for ``vectorization_mode="sync"`` or
    ``"async"`` and pass ``pad_visible=True``.)

    Raises:
        ValueError: ``num_envs`` is not a positive integer.
    """
    if isinstance(num_envs, bool) or not isinstance(num_envs, numbers.Integral) or num_envs < 1:
        raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
    made = env_id(kwargs["builtin"]) if "builtin" in kwargs else CUSTOM_ID
    kwargs.setdefault("pad_visible", True)
    return gym.vector.SyncVectorEnv([partial(gym.make, made, **kwargs) for _ in range(int(num_envs))])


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
                vector_entry_point=VECTOR_ENTRY_POINT,
            )
    if CUSTOM_ID not in gym.registry:
        gym.register(
            id=CUSTOM_ID,
            entry_point=CUSTOM_ENTRY_POINT,
            disable_env_checker=True,
            vector_entry_point=VECTOR_ENTRY_POINT,
        )
