"""PettingZoo-style module: ``parallel_env()``, ``env()`` (AEC) and ``raw_env()``."""

from __future__ import annotations

from typing import Any

from pettingzoo.utils import parallel_to_aec, wrappers

from gym_uav_formation.envs.formation_tracking import FormationTrackingEnv


def parallel_env(**kwargs: Any) -> FormationTrackingEnv:
    return FormationTrackingEnv(**kwargs)


def raw_env(**kwargs: Any):
    """The AEC version, unwrapped."""
    return parallel_to_aec(FormationTrackingEnv(**kwargs))


def env(**kwargs: Any):
    """The AEC version with PettingZoo's order-enforcing wrapper."""
    return wrappers.OrderEnforcingWrapper(raw_env(**kwargs))
