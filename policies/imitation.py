"""Imitation warm start for the graph MAPPO policy: DAgger data from a classical expert, then behaviour cloning.

Why: with the paper's reward alone, PPO on this 2-core machine learnt to survive but not to avoid
obstacles in 300k agent-steps (see ``policies/pretrained/README.md``). A privileged expert (the
IAPF baseline, which reads the obstacle map) labels the states; the student sees only its own
observation (voxels, graph, self state), so what it learns is the mapping from sensing to action.

- :func:`collect` plays episodes where, per step, the expert acts with probability ``beta`` and the
  student (if given) otherwise; every live agent's observation is stored with the *expert's*
  action for that state (DAgger, Ross et al. 2011: the student's own mistakes get labels too) and
  the reward, for Monte-Carlo value targets.
- :func:`behaviour_clone` maximises ``log pi(a_expert | o)`` of the hybrid distribution (both the
  primitive and its refinement) and, optionally, fits the centralized value head to the
  discounted returns through ValueNorm, so PPO fine-tuning starts from a sensible critic.
- :class:`RefinementNoise` flies a student with Gaussian noise on its refinement (DART, Laskey et
  al. 2017): the states its refinement errors lead to, labelled by the expert.
- :class:`Excursions` sends a flown UAV off its slot, up and ahead, now and then; :class:`RelabelFar`
  labels with the expert only the UAVs far from the target, and with the student's own decision
  elsewhere.
- With ``collect(..., soft_labels=True)`` every sample also carries the expert's best refinement
  and cost for *every* primitive and the observation's primitive mask (:data:`SOFT_KEYS`), which
  the losses ``"soft"`` and ``"safe-ce-mse"`` of :func:`behaviour_clone` use.

Voxels are stored as uint8 (1/255 steps) to keep a few hundred thousand samples in memory.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Optional, Sequence

import numpy as np
import torch

from gym_uav_formation.envs import FormationTrackingEnv
from gym_uav_formation.planning.primitives import PrimitiveLibrary
from policies.distribution import allowed_primitives

OBS_KEYS = ("self", "voxels", "nodes", "edges", "mask")
SOFT_KEYS = ("primitive_mask", "refine_all", "cost_all")
"""Optional per-sample arrays of soft labels: the observation's primitive mask (K,), and the expert's
best refinement (K, 9) and cost (K,) for every primitive (:meth:`IAPFController.primitive_labels`)."""


@dataclass
class Dataset:
    """Per-agent samples: observation arrays, the global state, expert flat actions and returns."""

    obs: dict[str, list[np.ndarray]] = field(default_factory=lambda: {k: [] for k in OBS_KEYS})
    state: list[np.ndarray] = field(default_factory=list)
    actions: list[np.ndarray] = field(default_factory=list)
    returns: list[np.ndarray] = field(default_factory=list)
    soft: dict[str, list[np.ndarray]] = field(default_factory=lambda: {k: [] for k in SOFT_KEYS})

    @property
    def has_soft_labels(self) -> bool:
        """Whether every sample carries the soft labels of :data:`SOFT_KEYS`."""
        return bool(self.actions) and all(sum(len(c) for c in self.soft[k]) == len(self) for k in SOFT_KEYS)

    def __len__(self) -> int:
        return sum(len(a) for a in self.actions)

    def add_episode(self, obs: dict[str, list], state: list, actions: list, rewards: list, gamma: float,
                    soft: Optional[dict[str, list]] = None) -> None:
        """One agent's episode; ``soft``: its :data:`SOFT_KEYS` arrays per step (all samples have them or none)."""
        if bool(soft) != bool(any(self.soft.values())) and self.actions:
            raise ValueError("a dataset's samples must all have soft labels or none")
        rewards = np.asarray(rewards, dtype=np.float64)
        ret = np.zeros_like(rewards)
        acc = 0.0
        for t in range(len(rewards) - 1, -1, -1):  # one agent's episode, truncation treated as the end
            acc = rewards[t] + gamma * acc
            ret[t] = acc
        for k in OBS_KEYS:
            arr = np.stack(obs[k])
            self.obs[k].append((np.rint(arr * 255).astype(np.uint8)) if k == "voxels" else arr.astype(np.float32))
        self.state.append(np.stack(state).astype(np.float32))
        self.actions.append(np.stack(actions).astype(np.float32))
        self.returns.append(ret.astype(np.float32))
        for k in SOFT_KEYS if soft else ():
            self.soft[k].append(np.stack(soft[k]).astype(np.int8 if k == "primitive_mask" else np.float32))

    def save(self, path) -> None:
        """Write every sample to one ``.npz`` (uncompressed; voxels stay uint8)."""
        np.savez(path, **self.arrays())

    @classmethod
    def load(cls, path) -> "Dataset":
        """A dataset holding the samples of a file written by :meth:`save` (more can be added)."""
        with np.load(path) as f:
            missing = [k for k in OBS_KEYS + ("state", "actions", "returns") if k not in f.files]
            if missing:
                raise ValueError(f"{path} is not a saved Dataset: it lacks {missing}")
            data = cls()
            for k in OBS_KEYS:
                data.obs[k].append(f[k])
            data.state.append(f["state"])
            data.actions.append(f["actions"])
            data.returns.append(f["returns"])
            if all(k in f.files for k in SOFT_KEYS):
                for k in SOFT_KEYS:
                    data.soft[k].append(f[k])
        return data

    def merge(self, other: "Dataset") -> "Dataset":
        """Append ``other``'s samples (their arrays are shared, not copied); the soft labels are kept
        only when both datasets have them. Returns self."""
        keep_soft = (self.has_soft_labels or not self.actions) and other.has_soft_labels
        for k in OBS_KEYS:
            self.obs[k].extend(other.obs[k])
        self.state.extend(other.state)
        self.actions.extend(other.actions)
        self.returns.extend(other.returns)
        for k in SOFT_KEYS:
            self.soft[k] = self.soft[k] + other.soft[k] if keep_soft else []
        return self

    def arrays(self) -> dict[str, np.ndarray]:
        """Every sample as one array per key. The episode chunks are merged in place, so a second call
        (a round's fit after its save) copies nothing; the arrays are the dataset's own, not copies."""
        if not self.actions:
            raise ValueError("the dataset is empty")
        soft = self.soft if self.has_soft_labels else {}
        for chunks in (*self.obs.values(), self.state, self.actions, self.returns, *soft.values()):
            if len(chunks) > 1:
                chunks[:] = [np.concatenate(chunks)]
        out = {k: v[0] for k, v in self.obs.items()}
        out.update(state=self.state[0], actions=self.actions[0], returns=self.returns[0])
        out.update({k: v[0] for k, v in soft.items()})
        return out


def expert_flat_actions(actions: dict[str, dict[str, Any]]) -> dict[str, np.ndarray]:
    """The env's per-agent action dicts as the policy's flat ``[k, u (9)]`` rows."""
    return {a: np.concatenate([[float(v["primitive"])], np.asarray(v["refine"], np.float32)]) for a, v in actions.items()}


class RefinementNoise:
    """An ``act``-protocol controller with Gaussian noise of standard deviation ``std`` on every
    refinement (its ``[-1, 1]`` units), clipped back to ``[-1, 1]``; the primitive is left as it is.

    DART (Laskey et al. 2017) for the DAgger rounds of :func:`collect`: the students lose UAVs
    where their refinement strays from the expert's (a sum of squared errors of about 0.035 over the
    9 values, so about 0.06 each, which on the terminal velocity is about 0.5 m/s), in states their
    deterministic flights rarely reach. The noise puts such states in the data, with the expert's
    labels. The generator is reseeded at every :meth:`reset` from ``seed`` and the episode's
    ``env_info["seed"]``, so an episode's noise depends on neither the episode order nor the process.
    """

    def __init__(self, controller: Any, std: float, seed: int = 0) -> None:
        if not (np.isfinite(std) and std >= 0):
            raise ValueError(f"the refinement noise must be finite and >= 0, got {std!r}")
        self.controller, self.std, self.seed = controller, float(std), int(seed)
        self._rng = np.random.default_rng(self.seed)

    def reset(self, env_info: Optional[dict] = None) -> None:
        self.controller.reset(env_info)
        episode = (env_info or {}).get("seed")
        self._rng = np.random.default_rng([self.seed] + ([] if episode is None else [int(episode)]))

    def act(self, observations: dict) -> dict:
        actions = self.controller.act(observations)
        out = {}
        for a in sorted(actions):  # a fixed draw order, whatever the dict's
            u = np.asarray(actions[a]["refine"])
            noisy = np.clip(u.astype(np.float64) + self.std * self._rng.standard_normal(u.shape), -1.0, 1.0)
            out[a] = {**actions[a], "refine": noisy.astype(u.dtype)}
        return {a: out[a] for a in actions}


class Excursions:
    """An ``act``-protocol controller that now and then sends one of its UAVs off its slot, up and ahead.

    The students' strays (the campaign's eighteenth session) climb around a cylinder, overshoot
    and then fly on ahead of the swarm until they leave the field; neither they nor the local
    planner turn back. Such states are rare in any flight, so the data has almost none. Here each
    UAV, with probability ``probability`` per episode, flies an excursion: for ``duration``
    decisions (drawn uniformly from the given range, from a start drawn uniformly from ``start``)
    its action is the wrapped controller's with the primitive moved to the top elevation row when
    the observation's ``primitive_mask`` allows it, and the refinement's terminal velocity set to
    ``speed`` m/s forward and ``climb`` m/s up (heading frame; ``[-1, 1]`` units of ``max_speed``).
    ``library`` is the env's primitive grid, which says where the top elevation row is.
    Afterwards the wrapped controller flies on from wherever the UAV got to, and :func:`collect`
    labels every state on the way. As :class:`RefinementNoise`, the draws are reseeded at every
    :meth:`reset` from ``seed`` and the episode's seed.
    """

    def __init__(self, controller: Any, probability: float, start: tuple[int, int] = (10, 150),
                 duration: tuple[int, int] = (8, 20), speed: float = 2.6, climb: float = 0.4,
                 max_speed: float = 7.5, library: PrimitiveLibrary = PrimitiveLibrary(), seed: int = 0) -> None:
        if not (0.0 <= probability <= 1.0):
            raise ValueError(f"the excursion probability must be in [0, 1], got {probability!r}")
        for name, (lo, hi) in (("start", start), ("duration", duration)):
            if not (0 <= int(lo) <= int(hi)):
                raise ValueError(f"the excursion {name} must be a range 0 <= lo <= hi, got {(lo, hi)!r}")
        if not (np.hypot(speed, climb) <= max_speed and max_speed > 0):
            raise ValueError(f"the excursion velocity ({speed}, {climb}) m/s must be within max_speed {max_speed}")
        self.controller, self.probability, self.seed = controller, float(probability), int(seed)
        self.start, self.duration = (int(start[0]), int(start[1])), (int(duration[0]), int(duration[1]))
        self.velocity = np.array([speed, 0.0, climb]) / max_speed
        self.library = library
        self.windows: dict[str, tuple[int, int]] = {}
        self._step = 0

    def reset(self, env_info: Optional[dict] = None) -> None:
        self.controller.reset(env_info)
        info = env_info or {}
        episode = info.get("seed")
        rng = np.random.default_rng([self.seed] + ([] if episode is None else [int(episode)]))
        self.windows = {}
        for a in sorted(info.get("agents", [])):
            fly, t0, k = rng.random() < self.probability, rng.integers(self.start[0], self.start[1] + 1), \
                rng.integers(self.duration[0], self.duration[1] + 1)
            if fly:
                self.windows[a] = (int(t0), int(t0 + k))
        self._step = 0

    def act(self, observations: dict) -> dict:
        actions = self.controller.act(observations)
        t, self._step = self._step, self._step + 1
        out = dict(actions)
        for a, (t0, t1) in self.windows.items():
            if a not in actions or not (t0 <= t < t1):
                continue
            k = int(actions[a]["primitive"])
            m_phi, _ = self.library.grid_of(k)
            up = int(self.library.index_of(m_phi[0], self.library.n_elevation - 1))
            mask = observations[a].get("primitive_mask")
            if mask is None or mask[up]:
                k = up
            u = np.asarray(actions[a]["refine"], dtype=np.float32).copy()
            u[3:6] = self.velocity
            out[a] = {"primitive": k, "refine": u}
        return out


class RelabelFar:
    """An expert for :func:`collect` that labels only the UAVs far from the estimated target.

    A UAV whose ``obs["self"][3:6]`` (estimated target minus its position) is longer than
    ``radius`` gets ``expert``'s action; every other UAV gets ``reference``'s (the student's own
    deterministic decision). A fit on such labels changes the student where the expert is wanted,
    a stray far from the swarm, and asks elsewhere only for what the student already does: every
    DAgger fit of the campaign so far lost ground near the obstacles it had learnt.
    """

    def __init__(self, expert: Any, reference: Any, radius: float) -> None:
        if not (np.isfinite(radius) and radius > 0):
            raise ValueError(f"the relabelling radius must be finite and > 0 m, got {radius!r}")
        self.expert, self.reference, self.radius = expert, reference, float(radius)
        self.relabelled = 0

    def reset(self, env_info: Optional[dict] = None) -> None:
        self.expert.reset(env_info)
        self.reference.reset(env_info)

    def act(self, observations: dict) -> dict:
        out = self.reference.act(observations)
        far = [a for a, o in observations.items() if np.linalg.norm(np.asarray(o["self"][3:6], dtype=np.float64)) > self.radius]
        if far:
            labels = self.expert.act(observations)  # the expert plans every UAV at once
            out = {**out, **{a: labels[a] for a in far}}
            self.relabelled += len(far)
        return {a: out[a] for a in observations}


def collect(env_kwargs: dict, expert_factory: Callable[[], Any], seeds: Sequence[int], *,
            student: Optional[Any] = None, beta: float = 1.0, gamma: float = 0.99, rng_seed: int = 0,
            dataset: Optional[Dataset] = None, progress: Optional[Callable[[int, dict], None]] = None,
            soft_labels: bool = False) -> Dataset:
    """Play one episode per seed and return the expert-labelled samples (appended to ``dataset``).

    Args:
        env_kwargs: :class:`FormationTrackingEnv` keywords (scenario, num_uavs, dynamics, reward, ...).
        expert_factory: builds the expert controller (``reset(env_info)``, ``act(obs)``).
        seeds: episode seeds.
        student: a controller flown with probability ``1 - beta`` per step (None: always the expert).
        beta: probability that the expert's action is executed at a step.
        gamma: discount of the stored returns.
        soft_labels: also store every primitive's best refinement and cost (the expert's
            ``primitive_labels``, whose least-cost primitive is its action) and the observation's
            ``primitive_mask``, for the losses of :data:`SOFT_LOSSES`. Needs an env with the mask entry.
    """
    data = dataset if dataset is not None else Dataset()
    rng = np.random.default_rng(rng_seed)
    env = FormationTrackingEnv(**env_kwargs)
    expert = expert_factory()
    try:
        if soft_labels and not hasattr(expert, "primitive_labels"):
            raise TypeError(f"soft labels need an expert with primitive_labels(); {type(expert).__name__} has none")
        if soft_labels and not env.use_primitive_mask:
            raise ValueError("soft labels need the env's primitive_mask observation entry")
        for seed in seeds:
            obs, _ = env.reset(seed=int(seed))
            info = {"env": env, "num_uavs": env.num_uavs, "agents": list(env.agents), "seed": int(seed),
                    "dynamics": env.dynamics, "scenario": env_kwargs.get("scenario", "")}
            expert.reset(info)
            if student is not None:
                student.reset(info)
            per_agent = {a: {"obs": {k: [] for k in OBS_KEYS}, "state": [], "actions": [], "rewards": [],
                             "soft": {k: [] for k in SOFT_KEYS}} for a in env.possible_agents}
            metrics = {}
            while env.agents:
                live = {a: obs[a] for a in env.agents}
                state = env.state()
                if soft_labels:
                    per_primitive = expert.primitive_labels(live)
                    labels = {}
                    for a, (refine_all, cost_all) in per_primitive.items():
                        k = int(np.argmin(cost_all))
                        labels[a] = {"primitive": k, "refine": refine_all[k].copy()}
                        per_agent[a]["soft"]["primitive_mask"].append(live[a]["primitive_mask"])
                        per_agent[a]["soft"]["refine_all"].append(refine_all)
                        per_agent[a]["soft"]["cost_all"].append(cost_all)
                else:
                    labels = expert.act(live)
                flat = expert_flat_actions(labels)
                executed = labels if (student is None or rng.random() < beta) else student.act(live)
                for a in live:
                    buf = per_agent[a]
                    for k in OBS_KEYS:
                        buf["obs"][k].append(live[a][k])
                    buf["state"].append(state)
                    buf["actions"].append(flat[a])
                obs, rewards, _, _, infos = env.step(executed)
                for a, r in rewards.items():
                    per_agent[a]["rewards"].append(r)
                    if "episode" in infos[a]:
                        metrics = infos[a]["episode"]
            for buf in per_agent.values():
                if buf["actions"]:
                    data.add_episode(buf["obs"], buf["state"], buf["actions"], buf["rewards"], gamma,
                                     soft=buf["soft"] if soft_labels else None)
            if progress is not None:
                progress(int(seed), metrics)
    finally:
        env.close()
    return data


LOSSES = ("nll", "ce-mse", "masked-ce-mse", "soft", "safe-ce-mse")
SOFT_LOSSES = ("soft", "safe-ce-mse")
"""The losses that need the soft labels of :data:`SOFT_KEYS`."""
LR_SCHEDULES = ("constant", "cosine")
"""The learning-rate schedules of :func:`behaviour_clone`, one per fit."""


def _soft_targets(arrays: dict[str, np.ndarray], idx: np.ndarray,
                  temperature: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Soft primitive targets (B, K), the allowed primitives as 0/1 (B, K), the expert's refinements
    (B, K, 9) and its costs (B, K), +inf where not allowed.

    A row whose mask allows nothing allows everything (:func:`policies.distribution.allowed_primitives`).
    """
    allowed = allowed_primitives(torch.as_tensor(arrays["primitive_mask"][idx]))
    cost = torch.as_tensor(arrays["cost_all"][idx], dtype=torch.float32).masked_fill(~allowed, float("inf"))
    target = torch.softmax(-(cost - cost.min(dim=1, keepdim=True).values) / temperature, dim=1)
    return target, allowed.float(), torch.as_tensor(arrays["refine_all"][idx], dtype=torch.float32), cost


def primitive_masks(arrays: dict[str, np.ndarray], mask_kwargs: dict, batch: int = 2048) -> np.ndarray:
    """(n, K) int8: the primitive mask of every stored sample, recomputed from its observation.

    ``mask_kwargs`` are the env's (:attr:`FormationTrackingEnv.mask_kwargs`). The stored voxels are
    the uint8 ones (1/255 steps), so a mask may differ from the one the sample flew with where a
    clearance was within quantisation of zero. About 0.25 ms per sample here.
    """
    from gym_uav_formation.action_mask import primitive_mask

    n = len(arrays["actions"])
    return np.concatenate([primitive_mask(arrays["self"][i:i + batch, :3], arrays["voxels"][i:i + batch] / 255.0,
                                          arrays["nodes"][i:i + batch], arrays["mask"][i:i + batch], **mask_kwargs)
                           for i in range(0, n, batch)])


def _batch(arrays: dict[str, np.ndarray], idx: np.ndarray) -> dict[str, torch.Tensor]:
    out = {k: torch.as_tensor(arrays[k][idx], dtype=torch.float32) for k in OBS_KEYS + ("state",)}
    out["voxels"] = out["voxels"] / 255.0
    return out


def behaviour_clone(policy, data: Dataset | dict[str, np.ndarray], *, epochs: int = 5, batch_size: int = 256,
                    learning_rate: float = 3e-4, value_coef: float = 0.5, fit_value: bool = True, seed: int = 0,
                    loss: str = "nll", refine_weight: float = 10.0, soft_temperature: float = 1e-3,
                    unsafe_weight: float = 5.0, unsafe_gap: float = 1.0, lr_schedule: str = "constant",
                    mask_kwargs: Optional[dict] = None, log: Optional[Callable[[int, dict], None]] = None) -> list[dict]:
    """Fit ``policy`` (a :class:`~policies.policy.GraphMAPPOPolicy`) to the expert actions in ``data``.

    ``loss="nll"`` minimises ``-log pi(a | o)`` (primitive and refinement). ``loss="ce-mse"``
    minimises the primitive's cross-entropy plus ``refine_weight`` times the squared error of the
    expert primitive's refinement mean, which is what the deterministic controller flies; the
    Gaussian's ``log_std`` is left as it is. Why: at the campaign's ``log_std`` of -3 the refinement
    part of the NLL is about 20 nats with gradients ``1 / sigma^2`` = 400 times its error, so under
    gradient clipping the primitive's logits barely move (the primitive accuracy stays flat over
    epochs).

    ``loss="soft"`` needs the soft labels of :data:`SOFT_KEYS` (``collect(..., soft_labels=True)``)
    and trains the *masked* distribution, as it is deployed. Its primitive target is
    ``softmax(-(cost_k - min cost) / soft_temperature)`` over the primitives the sample's mask
    allows, and its refinement term is the squared error of *every* allowed primitive's refinement
    mean against the expert's best refinement of that primitive, averaged over them, times
    ``refine_weight``. Why: the expert's single label is a noisy pick among primitives that reach
    its goal about equally well (the hard labels plateau at about 69 % accuracy), and a student that
    picks another of them then flies that primitive with a refinement nobody taught it. The metrics
    then compare with the best *allowed* primitive and its refinement.

    ``loss="safe-ce-mse"`` also needs the soft labels and trains the masked distribution: the
    cross-entropy and refinement error of ``"ce-mse"`` on the best *allowed* primitive, plus
    ``unsafe_weight`` times the probability the student puts on allowed primitives that the expert
    scores as unsafe (cost more than ``unsafe_gap`` above the best allowed one: its clearance term
    dominates). Why: every student picked such a primitive in about 2 % of its decisions, also on
    its own training samples after more epochs of ``"ce-mse"`` or ``"soft"``; the cross-entropy of
    the ambiguous, safe majority of samples outweighs these few. With ``unsafe_weight=5`` one epoch
    halved that rate on those samples (``policies/pretrained/campaign/README.md``).

    ``loss="masked-ce-mse"`` is ``"ce-mse"`` on the *masked* distribution: the cross-entropy is over
    the primitives the sample's mask allows, with the label's own primitive always among them (a
    label the mask forbids would have infinite cross-entropy: 2.3 % of the eighteenth session's
    samples, 11 % of its teacher's labels beyond 8 m), and the primitive accuracy compares the
    masked choice. The mask is the dataset's ``primitive_mask``
    where it has one (soft labels), else it is recomputed from the stored observations with
    ``mask_kwargs`` (:func:`primitive_masks`; the env's :attr:`~FormationTrackingEnv.mask_kwargs`).
    Why: ``"ce-mse"`` fits the unmasked distribution. The campaign's students pick the label among
    the allowed primitives on 99.9 % of their own near-obstacle samples, but their unmasked favourite
    is the label on only 91 %, so a hard-label fit changed the network on the other 9 % for nothing
    deployment sees (``policies/pretrained/campaign/README.md``, the nineteenth session).

    With ``fit_value``, each loss adds ``value_coef`` times the MSE of the value head on
    ValueNorm-normalized returns. Returns per-epoch means of the losses and the primitive accuracy
    of the deterministic action, and ``lr``, the learning rate at the epoch's end.

    ``lr_schedule="cosine"`` anneals the learning rate from ``learning_rate`` to 0 over the fit
    (:class:`torch.optim.lr_scheduler.CosineAnnealingLR`, one step per batch); ``"constant"``
    keeps it. Why: at a constant 1e-3 the checkpoints of consecutive DAgger rounds on the same
    samples differed by 4 against 15 UAVs lost of 600 (``dg24``), the noise of where Adam stops.
    """
    if loss not in LOSSES:
        raise ValueError(f"loss must be one of {LOSSES}, got {loss!r}")
    arrays = data.arrays() if isinstance(data, Dataset) else data
    n = len(arrays["actions"])
    if n == 0:
        raise ValueError("the dataset is empty")
    soft, safe = loss == "soft", loss == "safe-ce-mse"
    if loss in SOFT_LOSSES and not all(k in arrays for k in SOFT_KEYS):
        raise ValueError(f"loss={loss!r} needs the soft labels {SOFT_KEYS} (collect(..., soft_labels=True))")
    if soft and not (np.isfinite(soft_temperature) and soft_temperature > 0):
        raise ValueError(f"soft_temperature must be > 0, got {soft_temperature!r}")
    if lr_schedule not in LR_SCHEDULES:
        raise ValueError(f"lr_schedule must be one of {LR_SCHEDULES}, got {lr_schedule!r}")
    if safe and not (np.isfinite(unsafe_weight) and unsafe_weight >= 0 and np.isfinite(unsafe_gap) and unsafe_gap > 0):
        raise ValueError(f"unsafe_weight must be >= 0 and unsafe_gap > 0, got {unsafe_weight!r} and {unsafe_gap!r}")
    masks = None
    if loss == "masked-ce-mse":
        if "primitive_mask" in arrays:
            masks = np.asarray(arrays["primitive_mask"])
        elif mask_kwargs is None:
            raise ValueError("loss='masked-ce-mse' needs mask_kwargs (the env's mask_kwargs) for a dataset without primitive_mask")
        else:
            masks = primitive_masks(arrays, mask_kwargs)
    gen = np.random.default_rng(seed)
    optim = torch.optim.Adam(policy.parameters(), lr=learning_rate)
    steps = epochs * -(-n // batch_size)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(optim, T_max=steps) if lr_schedule == "cosine" else None
    returns = torch.as_tensor(arrays["returns"])
    if fit_value and policy.use_value_norm:
        policy.value_normalizer.update(returns)
    history = []
    policy.set_training_mode(True)
    for epoch in range(epochs):
        order = gen.permutation(n)
        sums = {"nll": 0.0, "primitive_ce": 0.0, "refine_mse": 0.0, "value_loss": 0.0, "primitive_accuracy": 0.0,
                **({"soft_ce": 0.0, "refine_mse_all": 0.0} if soft else {}),
                **({"unsafe_mass": 0.0} if safe else {})}
        for start in range(0, n, batch_size):
            idx = order[start:start + batch_size]
            obs = _batch(arrays, idx)
            features = policy.extract_features(obs)
            latent_pi, latent_vf = policy.mlp_extractor(features)
            if soft or safe:
                target, allowed, refine_all, cost = _soft_targets(arrays, idx, soft_temperature)
                dist = policy._get_action_dist_from_latent(latent_pi, allowed)
                best = target.argmax(dim=1)
                actions = torch.cat([best[:, None].float(), refine_all[torch.arange(len(idx)), best]], dim=1)
            elif masks is not None:
                actions = torch.as_tensor(arrays["actions"][idx])
                allowed = allowed_primitives(torch.as_tensor(masks[idx]))
                allowed[torch.arange(len(idx)), policy.action_dist.primitive_index(actions)] = True  # the label is always allowed
                dist = policy._get_action_dist_from_latent(latent_pi, allowed.float())
            else:
                actions = torch.as_tensor(arrays["actions"][idx])
                dist = policy._get_action_dist_from_latent(latent_pi)
            lp_d, lp_p = dist.log_prob_parts(actions)
            nll, ce = -(lp_d + lp_p).mean(), -lp_d.mean()
            mse = ((actions[:, 1:] - dist.refine_mean(dist.primitive_index(actions))) ** 2).sum(dim=-1).mean()
            if soft:
                soft_ce = -(target * dist.distribution.logits).sum(dim=1).mean()  # logits are log-probabilities
                weight = allowed / allowed.sum(dim=1, keepdim=True)
                mse_all = (weight * ((dist.refine_means_all() - refine_all) ** 2).sum(dim=-1)).sum(dim=1).mean()
                total = soft_ce + refine_weight * mse_all
                sums["soft_ce"] += float(soft_ce.detach()) * len(idx)
                sums["refine_mse_all"] += float(mse_all.detach()) * len(idx)
            elif safe:
                unsafe = cost - cost.gather(1, best[:, None]) > unsafe_gap  # +inf (not allowed) is masked anyway
                unsafe &= allowed > 0
                mass = (dist.distribution.probs * unsafe.float()).sum(dim=1).mean()
                total = ce + refine_weight * mse + unsafe_weight * mass
                sums["unsafe_mass"] += float(mass.detach()) * len(idx)
            else:
                total = nll if loss == "nll" else ce + refine_weight * mse  # ce-mse, masked-ce-mse
            if fit_value:
                value_target = returns[idx]
                if policy.use_value_norm:
                    value_target = policy.value_normalizer.normalize(value_target)
                value_loss = torch.nn.functional.mse_loss(policy.value_net(latent_vf).flatten(), value_target)
                total = total + value_coef * value_loss
                sums["value_loss"] += float(value_loss.detach()) * len(idx)
            optim.zero_grad()
            total.backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), 10.0)
            optim.step()
            if sched is not None:
                sched.step()
            with torch.no_grad():
                acc = (dist.distribution.probs.argmax(dim=1) == actions[:, 0].long()).float().mean()
            sums["nll"] += float(nll.detach()) * len(idx)
            sums["primitive_ce"] += float(ce.detach()) * len(idx)
            sums["refine_mse"] += float(mse.detach()) * len(idx)
            sums["primitive_accuracy"] += float(acc) * len(idx)
        row = {**{k: v / n for k, v in sums.items()}, "lr": optim.param_groups[0]["lr"]}
        history.append(row)
        if log is not None:
            log(epoch, row)
    policy.set_training_mode(False)
    return history
