"""An RLlib checkpoint as a controller: the same ``act(observations)`` protocol as the SB3 policy.

:func:`load_rllib_controller` restores the :class:`policies.rllib.module.GraphMAPPORLModule` of a
checkpoint directory (an ``Algorithm.save_to_path`` directory, or the module's own directory) and
puts its graph policy behind :class:`policies.controllers.PolicyController` (deterministic,
primitive mask as trained), so evaluation runs exactly the code path of the SB3 policy.

:func:`resolve_checkpoint` is this package's resolver in the ``gym_uav_formation.checkpoints``
entry-point group (setup.cfg), so ``uav-formation eval --controller <checkpoint dir>`` works and
``gym_uav_formation`` still imports nothing from ``policies``. It imports no Ray until it meets
an RLlib checkpoint.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Callable, Optional

from policies.controllers import PolicyController

__all__ = ["load_rllib_controller", "module_dir", "resolve_checkpoint", "MODULE_ID"]

MODULE_ID = "shared_policy"  # policies.rllib.algorithm.MODULE_ID (not imported: that module imports Ray)
_MODULE_FILE = "module_state.pkl"


def module_dir(path: str | Path, module_id: str = MODULE_ID) -> Path:
    """The RLModule directory inside an algorithm checkpoint (or ``path`` itself when it is one)."""
    path = Path(path)
    for candidate in (path, path / "learner_group" / "learner" / "rl_module" / module_id):
        if (candidate / _MODULE_FILE).is_file() and (candidate / "class_and_ctor_args.pkl").is_file():
            return candidate
    raise ValueError(f"{str(path)!r} is not an RLlib checkpoint with module {module_id!r} "
                     f"(no {_MODULE_FILE} in it or in learner_group/learner/rl_module/{module_id})")


def load_module(path: str | Path, module_id: str = MODULE_ID):
    """The :class:`GraphMAPPORLModule` of a checkpoint (needs the ``rllib`` extra)."""
    try:
        from ray.rllib.core.rl_module.rl_module import RLModule
    except ImportError as e:
        raise ValueError(f"{str(path)!r} is an RLlib checkpoint: loading it needs the rllib extra "
                         "(pip install -e \".[rllib]\")") from e
    return RLModule.from_checkpoint(str(module_dir(path, module_id).resolve()))  # pyarrow wants an absolute path


def load_rllib_controller(path: str | Path, module_id: str = MODULE_ID, deterministic: bool = True,
                          **kwargs) -> PolicyController:
    """A :class:`PolicyController` over the checkpoint's graph policy (``kwargs`` go to it)."""
    module = load_module(path, module_id)
    if not hasattr(module, "policy"):  # the multi-module directory was given
        module = module[module_id]
    policy = module.policy.eval()
    return PolicyController(policy, deterministic=deterministic, **kwargs)


def _is_rllib_checkpoint(path: Path) -> bool:
    return path.is_dir() and ((path / "rllib_checkpoint.json").is_file() or (path / _MODULE_FILE).is_file())


def resolve_checkpoint(spec: str) -> Optional[Callable[..., PolicyController]]:
    """The ``gym_uav_formation.checkpoints`` resolver for RLlib checkpoint directories; None for other specs."""
    path = Path(spec)
    if not _is_rllib_checkpoint(path):
        return None
    module_dir(path)  # a checkpoint without the shared module: ValueError now, not at evaluation time
    factory = functools.partial(load_rllib_controller, str(path))
    factory.accepts_shield = True  # type: ignore[attr-defined]
    return factory
