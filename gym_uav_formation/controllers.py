"""The controller protocol, the name registry and an action check that runs before the env sees anything.

A *controller* drives every UAV of a :class:`~gym_uav_formation.envs.FormationTrackingEnv`:

- ``reset(env_info)`` once per episode, after ``env.reset(seed)`` and before the first ``act``;
  ``env_info = {"env", "num_uavs", "agents", "scenario", "seed", "dynamics"}`` (``env`` gives
  privileged state, e.g. the formation template and the obstacle map, to classical baselines);
- ``act(observations) -> actions``: ``{agent: obs}`` of the live agents to
  ``{agent: {"primitive": int in [0, 15), "refine": (9,) in [-1, 1]}}``;
- optionally ``env_kwargs``: a dict of env keywords the controller needs in the envs it flies (the
  shipped policy's ``guidance_size_weight``). The harness builds its envs with them, under the
  caller's own ``env_kwargs``; :func:`controller_env_kwargs` reads it.

:func:`make_controller` builds one from a *spec*:

- a built-in name (:data:`BUILTIN`: ``random``, ``fly-at-target``, ``iapf``, ``vrb``, ``leader``, and
  ``slot-planner``, the privileged DAgger teacher, ``sensor-planner``, its variant that avoids
  obstacles from each UAV's own voxel map, and ``local-planner``, which also keeps the formation
  from observed quantities only);
- the name of an entry point in the group :data:`ENTRY_POINT_GROUP` of any installed distribution,
  e.g. in its ``pyproject.toml``::

      [project.entry-points."gym_uav_formation.controllers"]
      mine = "mypkg.control:MyController"

  The learned policies come in this way too: this project's ``setup.cfg`` registers ``mappo``
  (the shipped controller), ``mappo-bare`` (its network alone) and ``mappo-unshielded`` (a deprecated
  alias of ``mappo``) from its ``policies`` package;
- ``module:attr`` (``attr`` a class or factory, called with the keyword arguments, or an instance);
- a checkpoint that a *resolver* in the group :data:`CHECKPOINT_GROUP` claims. A resolver is a
  callable ``resolver(spec) -> factory | None``: it returns a factory of controllers (called with
  the keyword arguments) for the specs it reads, ``None`` for the others, and raises
  ``ValueError`` for a spec it reads but cannot load (a missing file). ``policies`` registers one
  for MAPPO ``.zip`` checkpoints::

      [options.entry_points]
      gym_uav_formation.checkpoints =
          mappo-zip = policies.controllers:resolve_checkpoint

- any of these followed by ``+shield``: the same controller behind the sensing-based collision
  shield of :mod:`gym_uav_formation.shield`. A factory with ``accepts_shield = True`` is built with
  ``shield=True`` (a learned policy ranks the safe primitives by its own logits); any other
  controller is wrapped in :class:`~gym_uav_formation.shield.ShieldedController`.

This module imports nothing from the learning package: every learned controller comes in through
the entry points above, as a third party's would.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import os
import sys
from typing import Any, Optional, Protocol, runtime_checkable

import numpy as np

__all__ = ["Controller", "BUILTIN", "ENTRY_POINT_GROUP", "CHECKPOINT_GROUP", "available_controllers", "checkpoint_resolvers",
           "controller_sources",
           "resolve_spec", "make_controller", "checked_act", "controller_name", "controller_env_kwargs"]

ENTRY_POINT_GROUP = "gym_uav_formation.controllers"
CHECKPOINT_GROUP = "gym_uav_formation.checkpoints"

#: Built-in controller names and the ``module:attr`` they resolve to (imported on use).
BUILTIN: dict[str, str] = {
    "random": "gym_uav_formation.baselines.reference:RandomController",
    "fly-at-target": "gym_uav_formation.baselines.reference:FlyAtTargetController",
    "iapf": "gym_uav_formation.baselines.iapf:IAPFController",
    "vrb": "gym_uav_formation.baselines.vrb:VRBController",
    "leader": "gym_uav_formation.baselines.leader:LeaderFollowerController",
    "slot-planner": "gym_uav_formation.baselines.slot_planner:SlotPlannerController",
    "sensor-planner": "gym_uav_formation.baselines.sensor_planner:SensorPlannerController",
    "local-planner": "gym_uav_formation.baselines.sensor_planner:LocalPlannerController",
}

SHIELD_SUFFIX = "+shield"


@runtime_checkable
class Controller(Protocol):
    """Anything with ``reset(env_info)`` and ``act(observations) -> actions`` (see the module docstring)."""

    def reset(self, env_info: dict) -> None: ...

    def act(self, observations: dict) -> dict: ...


def _entry_points(group: str = ENTRY_POINT_GROUP) -> dict[str, importlib.metadata.EntryPoint]:
    return {ep.name: ep for ep in importlib.metadata.entry_points(group=group)}


def _origin(ep: importlib.metadata.EntryPoint) -> str:
    dist = getattr(ep, "dist", None)
    return f"entry point of {dist.name}" if dist is not None else "entry point"


def controller_sources() -> dict[str, tuple[str, str]]:
    """``{name: (origin, target)}``: ``origin`` is ``"built-in"`` or ``"entry point of <distribution>"``."""
    out = {name: ("built-in", target) for name, target in BUILTIN.items()}
    for name, ep in sorted(_entry_points().items()):
        out.setdefault(name, (_origin(ep), ep.value))
    return out


def checkpoint_resolvers() -> dict[str, tuple[str, str]]:
    """``{name: (origin, target)}`` of the installed checkpoint resolvers (:data:`CHECKPOINT_GROUP`)."""
    return {name: (_origin(ep), ep.value) for name, ep in sorted(_entry_points(CHECKPOINT_GROUP).items())}


def _resolve_checkpoint(spec: str) -> Any:
    for name, ep in sorted(_entry_points(CHECKPOINT_GROUP).items()):
        try:
            resolver = ep.load()
        except (ImportError, AttributeError):
            continue  # a resolver whose package cannot load (e.g. torch missing) claims nothing
        factory = resolver(spec)
        if factory is not None:
            return factory
    return None


def available_controllers() -> dict[str, str]:
    """``{name: source}`` of every named controller: the built-ins, then installed entry points.

    An entry point with a built-in's name does not replace the built-in.
    """
    out = dict(BUILTIN)
    for name, ep in sorted(_entry_points().items()):
        out.setdefault(name, ep.value)
    return out


def _import_attr(target: str, spec: str) -> Any:
    module_name, _, attr = target.partition(":")
    if not module_name or not attr:
        raise ValueError(f"controller spec {spec!r}: expected 'module:attr', got {target!r}")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        cwd = os.getcwd()
        # a console script does not put the working directory on sys.path (``python -m`` does);
        # look there too, so `uav-formation eval --controller examples.my_algo:Ctrl` works from a checkout
        missing_is_ours = exc.name is not None and (module_name == exc.name or module_name.startswith(exc.name + "."))
        if not missing_is_ours or cwd in sys.path or "" in sys.path:
            raise ValueError(f"controller spec {spec!r}: cannot import {module_name!r} ({exc})") from None
        sys.path.append(cwd)
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc2:
            sys.path.remove(cwd)
            raise ValueError(f"controller spec {spec!r}: cannot import {module_name!r} ({exc2})") from None
    obj = module
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ValueError(f"controller spec {spec!r}: module {module_name!r} has no attribute {attr!r}") from None
    return obj


def resolve_spec(spec: str) -> Any:
    """The object a spec names (class, factory, instance or checkpoint path), imported but not called.

    Raises:
        ValueError: unknown name (the message lists the available ones), a module that cannot be
            imported, a missing attribute or a missing checkpoint file.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise ValueError(f"controller spec must be a non-empty string, got {spec!r}")
    spec = spec.strip()
    if spec.endswith(SHIELD_SUFFIX) and len(spec) > len(SHIELD_SUFFIX):  # validated as the controller it wraps
        return resolve_spec(spec[: -len(SHIELD_SUFFIX)])
    if spec in BUILTIN:
        return _import_attr(BUILTIN[spec], spec)
    eps = _entry_points()
    if spec in eps:
        try:
            return eps[spec].load()
        except (ImportError, AttributeError) as exc:
            raise ValueError(f"controller {spec!r} (entry point {eps[spec].value!r}) cannot be loaded: {exc}") from None
    if ":" in spec and not os.path.exists(spec):
        return _import_attr(spec, spec)
    factory = _resolve_checkpoint(spec)
    if factory is not None:
        return factory
    names = ", ".join(available_controllers())
    readers = ", ".join(checkpoint_resolvers()) or "none installed"
    raise ValueError(f"unknown controller {spec!r}; available: {names}; or give 'module:attr' or a checkpoint that an "
                     f"installed resolver reads (resolvers: {readers}; the train extra adds MAPPO .zip files)")


def _has_protocol(obj: Any) -> bool:
    return callable(getattr(obj, "reset", None)) and callable(getattr(obj, "act", None))


def controller_env_kwargs(ctrl: Any) -> dict:
    """The env keywords a controller asks for (its ``env_kwargs`` attribute, or of the controller it
    wraps as ``inner``); ``{}`` for one that asks for none."""
    kw = getattr(ctrl, "env_kwargs", None)
    if kw is None and getattr(ctrl, "inner", None) is not None:
        return controller_env_kwargs(ctrl.inner)
    if kw is not None and not isinstance(kw, dict):
        raise TypeError(f"a controller's env_kwargs must be a dict, got {type(kw).__name__}")
    return dict(kw or {})


def make_controller(spec: str, **kwargs: Any) -> Controller:
    """Build the controller a spec names (see the module docstring); ``kwargs`` go to its class or factory.

    Raises:
        ValueError: the spec does not resolve (see :func:`resolve_spec`).
        TypeError: the result has no callable ``reset`` and ``act``.
    """
    if isinstance(spec, str) and spec.strip().endswith(SHIELD_SUFFIX):
        inner = spec.strip()[: -len(SHIELD_SUFFIX)]
        if getattr(resolve_spec(inner), "accepts_shield", False):  # a learned policy ranks by its own logits
            return make_controller(inner, **{**kwargs, "shield": True})
        from gym_uav_formation.shield import ShieldedController

        ctrl = ShieldedController(make_controller(inner, **kwargs))
        ctrl.name = spec.strip()
        return ctrl
    target = resolve_spec(spec)
    if isinstance(target, type) or (callable(target) and not _has_protocol(target)):
        ctrl = target(**kwargs)  # a class or a factory
    else:
        if kwargs:
            raise TypeError(f"controller {spec!r} is an instance; it takes no keyword arguments (got {sorted(kwargs)})")
        ctrl = target
    if not _has_protocol(ctrl):
        raise TypeError(f"controller {spec!r} built a {type(ctrl).__name__}, which lacks callable reset(env_info) "
                        "and act(observations)")
    return ctrl


def controller_name(controller: Any) -> str:
    """A readable name for messages: its ``name`` attribute, else its class name."""
    name = getattr(controller, "name", None)
    return name if isinstance(name, str) and name else type(controller).__name__


def checked_act(controller: Controller, observations: dict, env: Any = None, name: Optional[str] = None) -> dict:
    """``controller.act(observations)``, validated: exactly the live agents, well-formed finite actions.

    Live agents are ``env.agents`` when ``env`` is given, else the keys of ``observations``.
    Returns the actions with ``primitive`` as ``int`` and ``refine`` as float32 (9,).

    Raises:
        ValueError: naming the controller, the agent and the problem, e.g. ``controller 'x'
            returned refine of shape (3,) for uav_0, expected (9,)``.
    """
    who = f"controller {name or controller_name(controller)!r}"
    actions = controller.act(observations)
    if not isinstance(actions, dict):
        raise ValueError(f"{who} returned {type(actions).__name__}, expected a dict {{agent: action}}")
    live = list(env.agents) if env is not None else list(observations)
    extra = [a for a in actions if a not in live]
    missing = [a for a in live if a not in actions]
    if missing:
        raise ValueError(f"{who} returned no action for live agents {missing}")
    if extra:
        raise ValueError(f"{who} returned actions for agents that are not live: {extra}")
    n_prim = env.library.n_primitives if env is not None and hasattr(env, "library") else 15
    out = {}
    for agent in live:
        act = actions[agent]
        if not isinstance(act, dict) or set(act) != {"primitive", "refine"}:
            got = sorted(act) if isinstance(act, dict) else type(act).__name__
            raise ValueError(f"{who} returned {got} for {agent}, expected a dict with keys 'primitive' and 'refine'")
        prim = np.asarray(act["primitive"])
        if prim.size != 1 or prim.dtype.kind not in "iuf" or not np.isfinite(prim).all() \
                or float(prim.reshape(-1)[0]) != int(prim.reshape(-1)[0]):
            raise ValueError(f"{who} returned primitive {act['primitive']!r} for {agent}, expected one integer")
        k = int(prim.reshape(-1)[0])
        if not 0 <= k < n_prim:
            raise ValueError(f"{who} returned primitive {k} for {agent}, expected an integer in [0, {n_prim - 1}]")
        try:
            ref = np.asarray(act["refine"], dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{who} returned a non-numeric refine for {agent}: {act['refine']!r}") from None
        if ref.shape != (9,):
            raise ValueError(f"{who} returned refine of shape {ref.shape} for {agent}, expected (9,)")
        if not np.all(np.isfinite(ref)):
            raise ValueError(f"{who} returned refine with NaN or inf for {agent}")
        if np.any(np.abs(ref) > 1.0 + 1e-6):
            raise ValueError(f"{who} returned refine outside [-1, 1] for {agent} (max |value| {np.abs(ref).max():.3g})")
        out[agent] = {"primitive": k, "refine": np.clip(ref, -1.0, 1.0).astype(np.float32)}
    return out
