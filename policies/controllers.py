"""Controllers with the ``act(observations) -> actions`` protocol: the trained policy and SB3 models.

The two numpy references, :class:`RandomController` and :class:`FlyAtTargetController`, live in
:mod:`gym_uav_formation.baselines.reference` and are re-exported here.

``act`` maps a PettingZoo observation dict ``{agent: obs}`` to the action dict for every agent in
it, for any number of agents. The trained policy's actor reads only the local observation (the
global ``state`` is for its critic), so a controller needs nothing but what the env returns.
"""

from __future__ import annotations

import dataclasses
import functools
import warnings
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np
import torch

from gym_uav_formation.action_mask import MaskConfig
from gym_uav_formation.baselines.reference import FlyAtTargetController, RandomController  # noqa: F401 (re-export)
from gym_uav_formation.envs.wrappers import decode_flat_actions

ActionDict = dict[str, dict[str, Any]]


def _flat_to_dict(agents: list[str], flat: np.ndarray, n_primitives: int = 15) -> ActionDict:
    prim, refine = decode_flat_actions(flat, n_primitives)
    return {a: {"primitive": int(prim[i]), "refine": refine[i]} for i, a in enumerate(agents)}


class PolicyController:
    """A trained :class:`policies.policy.GraphMAPPOPolicy` behind the ``act`` protocol.

    Deterministic by default (the most likely primitive and its mean refinement).
    ``primitive_mask`` (default: as the policy was trained, :attr:`GraphMAPPOPolicy.masked`): the
    primitive categorical is restricted to the primitives of the observation's ``primitive_mask``
    entry (computed from the observation with :func:`gym_uav_formation.action_mask.primitive_mask`
    when the entry is absent), exactly as in training. The mask is the one the policy was trained
    with: ``mask_config`` (default: the policy's :attr:`~policies.policy.GraphMAPPOPolicy.mask_config`,
    saved with the checkpoint). When it differs from the config of the env given to :meth:`reset`
    (an env not given is taken to have the default :class:`~gym_uav_formation.action_mask.MaskConfig`),
    the controller computes the mask itself from the observation with it, instead of reading the
    env's entry. A policy without a recorded config uses the env's entry.
    With :attr:`MaskConfig.fallback_brake` on, the rows whose mask has no clear primitive get
    :data:`~gym_uav_formation.action_mask.BRAKE_REFINEMENT` in place of the network's refinement, as the env
    built with that config flies them.
    With ``shield=True`` the primitive is chosen among those that
    :func:`gym_uav_formation.shield.primitive_clearance` finds clear of the agent's own voxel map
    (each with the refinement the policy gives it; with ``shield_neighbours`` also clear of the
    other UAVs, predicted at constant velocity): the most likely safe one (deterministic) or a
    sample of the policy's distribution restricted to them; the clearest when none is safe. The
    shield reads only the observation, so the controller stays decentralized.
    ``torchscript=True`` (deterministic, unshielded only) runs the frozen TorchScript actor of
    :func:`policies.export.export_torchscript` instead of the eager modules: the same actions,
    traced on the first call.
    """

    def __init__(self, policy, deterministic: bool = True, shield: bool = False, shield_horizon: float = 1.0,
                 shield_margin: float = 0.3, shield_neighbours: bool = True, primitive_mask: Optional[bool] = None,
                 torchscript: bool = False, mask_config: Optional[MaskConfig] = None) -> None:
        if mask_config is not None and not isinstance(mask_config, MaskConfig):
            raise TypeError(f"mask_config must be a MaskConfig, got {type(mask_config).__name__}")
        self.mask_config = mask_config if mask_config is not None else getattr(policy, "mask_config", None)
        if torchscript and (shield or not deterministic):
            raise ValueError("torchscript=True runs the deterministic actor: it needs deterministic=True and shield=False")
        self.torchscript = bool(torchscript)
        self._script: dict[int, torch.jit.ScriptModule] = {}  # traced actors by graph row count (torchscript=True)
        self._shield_params = None
        self.primitive_mask = bool(getattr(policy, "masked", False)) if primitive_mask is None else bool(primitive_mask)
        self.brake = bool(self.mask_config is not None and self.mask_config.fallback_brake)
        if self.brake and not self.primitive_mask:
            raise ValueError("mask_config.fallback_brake brakes where the mask has no clear primitive: it needs the mask "
                             "(primitive_mask=True)")
        self._boxed: Optional[np.ndarray] = None  # rows of the last act() with no clear primitive (brake on)
        if shield:
            from gym_uav_formation.shield import _check_settings
            from gym_uav_formation.sim.crazyflie import load_crazyflie

            _check_settings(shield_horizon, shield_margin)
            self._shield_params = load_crazyflie()  # the planner's limits, parsed once
        self.policy = policy.eval()
        self.deterministic = deterministic
        self.shield, self.shield_horizon, self.shield_margin = bool(shield), float(shield_horizon), float(shield_margin)
        self.shield_neighbours = bool(shield_neighbours)
        self.keys = [k for k in ("self", "voxels", "nodes", "edges", "mask")]
        self.interventions = 0
        self._plan: dict = {}  # the env's planning keywords for the shield, set by reset
        self._set_mask_semantics(None)

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """:class:`~gym_uav_formation.envs.FormationTrackingEnv` keywords this controller flies with: the
        policy's recorded ``guidance_size_weight`` and ``guidance_size_scale`` where the weight is not 0. The
        harness (:func:`gym_uav_formation.harness.evaluate.run_episode_job`) builds its envs with them;
        other callers pass them to the env themselves."""
        from policies.policy import GUIDANCE_KEYS

        if not float(getattr(self.policy, "guidance_size_weight", 0.0)):
            return {}
        return {k: float(getattr(self.policy, k)) for k in GUIDANCE_KEYS}

    def reset(self, env_info: Optional[dict] = None) -> None:
        self.interventions = 0
        if self.shield:  # the shield plans with the env's action semantics
            from gym_uav_formation.shield import env_planning

            self._plan = env_planning(env_info)
        env = (env_info or {}).get("env")
        self._set_mask_semantics(env)
        if env is not None and hasattr(env, "guidance_size_weight"):
            want = self.env_kwargs or {"guidance_size_weight": 0.0}
            have = {k: float(getattr(env, k, 1.0)) for k in want}
            if have != want:  # the observation itself differs (the guidance gradient); it cannot be mended here
                warnings.warn(f"this policy flies with {want} but the env has {have}: build the env with "
                              f"controller.env_kwargs", RuntimeWarning, stacklevel=2)

    def _set_mask_semantics(self, env) -> None:
        """The keywords of masks computed here (the env's action semantics, this controller's config)
        and whether the env's ``primitive_mask`` entry is that mask (an env not given: the default config)."""
        env_kwargs = dict(getattr(env, "mask_kwargs", {}))
        self._read_env_entry = self.mask_config is None or self.mask_config == env_kwargs.get("config", MaskConfig())
        self._mask_kwargs = env_kwargs if self.mask_config is None else {**env_kwargs, "config": self.mask_config}

    def _masks(self, observations: dict, agents: list[str], batch: dict[str, torch.Tensor]) -> torch.Tensor:
        if self.brake:  # the clearances themselves: the mask and the rows that brake
            from gym_uav_formation.action_mask import boxed_in, mask_from_clearance, primitive_clearances

            clear = primitive_clearances(batch["self"][:, :3].numpy(), batch["voxels"].numpy(), batch["nodes"].numpy(),
                                         batch["mask"].numpy(), **self._mask_kwargs)
            self._boxed = boxed_in(clear)
            rows = mask_from_clearance(clear, self.mask_config.fallback_tolerance)
        elif self._read_env_entry and all("primitive_mask" in observations[a] for a in agents):
            rows = np.stack([observations[a]["primitive_mask"] for a in agents])
        else:  # from the arrays already stacked for the network: the same numbers as observations_mask
            from gym_uav_formation.action_mask import primitive_mask

            rows = primitive_mask(batch["self"][:, :3].numpy(), batch["voxels"].numpy(), batch["nodes"].numpy(),
                                  batch["mask"].numpy(), **self._mask_kwargs)
        return torch.as_tensor(rows)

    @torch.no_grad()
    def act(self, observations: dict[str, dict[str, np.ndarray]]) -> ActionDict:
        agents = list(observations)
        if not agents:
            return {}
        batch = {k: torch.as_tensor(np.stack([observations[a][k] for a in agents]), dtype=torch.float32) for k in self.keys}
        pol = self.policy
        if self.torchscript:
            return self._act_script(agents, batch, observations)
        features = pol.features_extractor.actor_features(batch)
        latent = pol.mlp_extractor.policy_net(features)
        dist = pol._get_action_dist_from_latent(latent, self._masks(observations, agents, batch) if self.primitive_mask else None)
        if self.shield:
            flat = self._shielded(dist, batch)
        else:
            flat = dist.get_actions(deterministic=self.deterministic).cpu().numpy()
        return self._to_actions(agents, flat)

    def _to_actions(self, agents: list[str], flat: np.ndarray) -> ActionDict:
        """Flat (n, 10) actions as the action dict, braked where the mask had no clear primitive (brake on)."""
        if self.brake:
            from gym_uav_formation.action_mask import brake_where_boxed_in

            flat = np.concatenate([flat[:, :1], brake_where_boxed_in(flat[:, 1:], self._boxed)], axis=1)
        return _flat_to_dict(agents, flat, self.policy.action_dist.n_primitives)

    def _act_script(self, agents: list[str], batch: dict[str, torch.Tensor], observations: dict) -> ActionDict:
        from policies.export import DeterministicActor
        from policies.graph_attention import real_rows

        n_prim = self.policy.action_dist.n_primitives
        mask = self._masks(observations, agents, batch).float() if self.primitive_mask else torch.ones(len(agents), n_prim)
        # the graph rows trimmed to the real ones, as the eager graph net does: a trace bakes the row
        # count in, so there is one traced actor per count (a new one only when UAVs are lost)
        m = real_rows(batch["mask"])
        rows = {"nodes": batch["nodes"][:, :m], "edges": batch["edges"][:, :m], "mask": batch["mask"][:, :m]}
        inputs = tuple(rows.get(k, batch[k]) for k in self.keys) + (mask,)
        if m not in self._script:
            self._script[m] = torch.jit.freeze(torch.jit.trace(DeterministicActor(self.policy).eval(), inputs))
        k, refine = self._script[m](*inputs)
        return self._to_actions(agents, torch.cat([k.to(refine.dtype)[:, None], refine], dim=1).numpy())

    def _shielded(self, dist, batch: dict[str, torch.Tensor]) -> np.ndarray:
        from gym_uav_formation.shield import primitive_clearance, shield_choice

        means = dist.refine_means_all()  # (n, K, 9): the refinement the policy would give each primitive
        clear = primitive_clearance(batch["self"][:, :3].numpy(), batch["voxels"].numpy(), np.arange(dist.n_primitives),
                                    means.clamp(-1, 1).numpy(), horizon=self.shield_horizon, margin=self.shield_margin,
                                    params=self._shield_params, **self._plan,
                                    neighbours=batch["nodes"][:, 1:].numpy() if self.shield_neighbours else None,
                                    neighbour_mask=batch["mask"][:, 1:].numpy())
        logits = dist.distribution.logits
        if self.deterministic:
            k = shield_choice(logits.numpy(), clear)
        else:
            safe = torch.as_tensor(clear > 0)
            safe[~safe.any(dim=1)] = True  # nothing safe: sample from all (then take the clearest below)
            k = torch.distributions.Categorical(logits=logits.masked_fill(~safe, -torch.inf)).sample().numpy()
            none = ~(clear > 0).any(axis=1)
            k[none] = clear[none].argmax(axis=1)
        self.interventions += int((k != logits.argmax(dim=1).numpy()).sum())
        kt = torch.as_tensor(k, dtype=torch.long)
        # the chosen primitive's mean as mode() computes it (the same numbers as the unshielded path)
        u = dist.refine_mean(kt) if self.deterministic else dist.refine_distribution(kt).sample()
        return torch.cat([kt.to(u.dtype)[:, None], u], dim=1).numpy()


def load_policy(path: str | Path, deterministic: bool = True, **kwargs: Any) -> PolicyController:
    """Load any checkpoint saved by :class:`policies.mappo.MAPPO` (``.zip``); ``kwargs`` go to
    :class:`PolicyController` (``shield``, ``shield_horizon``, ``shield_margin``, ``shield_neighbours``)."""
    from policies.mappo import MAPPO

    model = MAPPO.load(str(path), device="cpu")
    return PolicyController(model.policy, deterministic=deterministic, **kwargs)


PRETRAINED = Path(__file__).resolve().parent / "pretrained" / "mappo_paper_medium_n6.zip"


def _pretrained_path() -> Path:
    if not PRETRAINED.is_file():
        raise FileNotFoundError(f"no pretrained checkpoint at {PRETRAINED}")
    return PRETRAINED


def load_pretrained(deterministic: bool = True, **kwargs: Any) -> PolicyController:
    """The controller shipped in ``policies/pretrained/`` (N = 6, full physics; its lineage: ``policies/pretrained/campaign``).

    The network with the primitive mask it was trained with and the mask's fallback brake (added after
    training), both read from the checkpoint's recorded :class:`~gym_uav_formation.action_mask.MaskConfig`:
    no shield and no privileged input (``policies/pretrained/README.md``). ``kwargs`` go to :class:`PolicyController`
    (``torchscript=True``, ``shield=True`` for the old shield on top).
    """
    return load_policy(_pretrained_path(), deterministic, **kwargs)


def load_pretrained_bare(deterministic: bool = True, **kwargs: Any) -> PolicyController:
    """The shipped network alone: no primitive mask, no brake, no shield (the bare row of the tables)."""
    from policies.mappo import MAPPO

    policy = MAPPO.load(str(_pretrained_path()), device="cpu").policy
    config = getattr(policy, "mask_config", None)
    bare = dataclasses.replace(config, fallback_brake=False) if config is not None else None
    return PolicyController(policy, deterministic, **{"primitive_mask": False, "mask_config": bare, **kwargs})


def load_pretrained_unshielded(deterministic: bool = True, **kwargs: Any) -> PolicyController:
    """Deprecated alias of :func:`load_pretrained`: the shipped controller has had no shield since the
    twenty-second campaign session. For the network alone use :func:`load_pretrained_bare`."""
    warnings.warn("'mappo-unshielded' is now the same controller as 'mappo' (the shipped one has no shield); "
                  "use 'mappo' for it, or 'mappo-bare' for the network alone", DeprecationWarning, stacklevel=2)
    return load_pretrained(deterministic, **kwargs)


def resolve_checkpoint(spec: str) -> Optional[Callable[..., PolicyController]]:
    """The ``gym_uav_formation.checkpoints`` resolver of this package: a factory for MAPPO ``.zip`` specs.

    Returns None for any other spec; raises ``ValueError`` for a ``.zip`` that does not exist.
    """
    if not spec.endswith(".zip"):
        return None
    if not Path(spec).is_file():
        raise ValueError(f"controller checkpoint {spec!r} does not exist")
    factory = functools.partial(load_policy, spec)
    factory.accepts_shield = True  # type: ignore[attr-defined]
    return factory


# `<spec>+shield` builds these with shield=True (the policy ranks the safe primitives by its own logits)
for _f in (load_policy, load_pretrained, load_pretrained_bare, load_pretrained_unshielded):
    _f.accepts_shield = True  # type: ignore[attr-defined]


class SB3Controller:
    """Any stable-baselines3 model with flat ``[primitive_index, refine (9)]`` actions behind the ``act`` protocol.

    Two observation layouts are recognised from ``model.observation_space``:

    - *per agent* (one slot per agent, :class:`policies.vec_env.PettingZooVecEnv`): the agents'
      observation dicts are stacked into a batch, actions come back ``(n_agents, 10)``; a ``"state"``
      key (centralized critic input) is filled from ``env.state()`` of the env given to :meth:`reset`;
    - *whole swarm* (:class:`~gym_uav_formation.envs.FormationTrackingGymEnv` under
      :class:`~gym_uav_formation.envs.FlatActionWrapper`): entries stacked on a leading axis of all
      ``num_uavs`` slots (zeros for terminated UAVs), actions ``(num_uavs, 10)``.

    Actions are decoded with :func:`~gym_uav_formation.envs.wrappers.decode_flat_actions` (index
    rounded and clipped, refinement clipped), as the wrapper and the vec env do.
    """

    def __init__(self, model, deterministic: bool = True, n_primitives: int = 15) -> None:
        self.model, self.deterministic, self.n_primitives = model, deterministic, n_primitives
        self.keys = list(model.observation_space.spaces)
        self.env = None

    def reset(self, env_info: Optional[dict] = None) -> None:
        self.env = (env_info or {}).get("env")

    def _swarm_layout(self, sample: dict) -> bool:
        key = next(k for k in self.keys if k in sample)
        return self.model.observation_space[key].shape != np.shape(sample[key])

    def _state(self) -> np.ndarray:
        if self.env is None:
            raise ValueError("this SB3 model reads the global 'state': call reset(env_info) with env_info['env']")
        return np.asarray(self.env.state(), dtype=np.float32)

    def act(self, observations: dict[str, dict[str, np.ndarray]]) -> ActionDict:
        agents = list(observations)
        if not agents:
            return {}
        first = observations[agents[0]]
        if self._swarm_layout(first):
            if self.env is None:
                raise ValueError("a whole-swarm SB3 model needs reset(env_info) with env_info['env'] to place the agents")
            index = self.env.agent_index
            obs = {k: np.zeros(self.model.observation_space[k].shape, np.float32) for k in self.keys}
            for a in agents:
                for k in self.keys:
                    obs[k][index[a]] = observations[a][k]
            flat, _ = self.model.predict(obs, deterministic=self.deterministic)
            prim, refine = decode_flat_actions(np.asarray(flat).reshape(-1, 10), self.n_primitives)
            return {a: {"primitive": int(prim[index[a]]), "refine": refine[index[a]]} for a in agents}
        batch = {}
        for k in self.keys:
            if k == "state" and k not in first:
                batch[k] = np.repeat(self._state()[None], len(agents), axis=0)
            else:
                batch[k] = np.stack([observations[a][k] for a in agents]).astype(np.float32)
        flat, _ = self.model.predict(batch, deterministic=self.deterministic)
        return _flat_to_dict(agents, np.asarray(flat).reshape(len(agents), -1), self.n_primitives)
