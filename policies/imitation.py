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

Voxels are stored as uint8 (1/255 steps) to keep a few hundred thousand samples in memory.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Optional, Sequence

import numpy as np
import torch

from gym_uav_formation.envs import FormationTrackingEnv

OBS_KEYS = ("self", "voxels", "nodes", "edges", "mask")


@dataclass
class Dataset:
    """Per-agent samples: observation arrays, the global state, expert flat actions and returns."""

    obs: dict[str, list[np.ndarray]] = field(default_factory=lambda: {k: [] for k in OBS_KEYS})
    state: list[np.ndarray] = field(default_factory=list)
    actions: list[np.ndarray] = field(default_factory=list)
    returns: list[np.ndarray] = field(default_factory=list)

    def __len__(self) -> int:
        return sum(len(a) for a in self.actions)

    def add_episode(self, obs: dict[str, list], state: list, actions: list, rewards: list, gamma: float) -> None:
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
        return data

    def arrays(self) -> dict[str, np.ndarray]:
        """Every sample as one array per key. The episode chunks are merged in place, so a second call
        (a round's fit after its save) copies nothing; the arrays are the dataset's own, not copies."""
        if not self.actions:
            raise ValueError("the dataset is empty")
        for chunks in (*self.obs.values(), self.state, self.actions, self.returns):
            if len(chunks) > 1:
                chunks[:] = [np.concatenate(chunks)]
        out = {k: v[0] for k, v in self.obs.items()}
        out.update(state=self.state[0], actions=self.actions[0], returns=self.returns[0])
        return out


def expert_flat_actions(actions: dict[str, dict[str, Any]]) -> dict[str, np.ndarray]:
    """The env's per-agent action dicts as the policy's flat ``[k, u (9)]`` rows."""
    return {a: np.concatenate([[float(v["primitive"])], np.asarray(v["refine"], np.float32)]) for a, v in actions.items()}


def collect(env_kwargs: dict, expert_factory: Callable[[], Any], seeds: Sequence[int], *,
            student: Optional[Any] = None, beta: float = 1.0, gamma: float = 0.99, rng_seed: int = 0,
            dataset: Optional[Dataset] = None, progress: Optional[Callable[[int, dict], None]] = None) -> Dataset:
    """Play one episode per seed and return the expert-labelled samples (appended to ``dataset``).

    Args:
        env_kwargs: :class:`FormationTrackingEnv` keywords (scenario, num_uavs, dynamics, reward, ...).
        expert_factory: builds the expert controller (``reset(env_info)``, ``act(obs)``).
        seeds: episode seeds.
        student: a controller flown with probability ``1 - beta`` per step (None: always the expert).
        beta: probability that the expert's action is executed at a step.
        gamma: discount of the stored returns.
    """
    data = dataset if dataset is not None else Dataset()
    rng = np.random.default_rng(rng_seed)
    env = FormationTrackingEnv(**env_kwargs)
    expert = expert_factory()
    try:
        for seed in seeds:
            obs, _ = env.reset(seed=int(seed))
            info = {"env": env, "num_uavs": env.num_uavs, "agents": list(env.agents), "seed": int(seed),
                    "dynamics": env.dynamics, "scenario": env_kwargs.get("scenario", "")}
            expert.reset(info)
            if student is not None:
                student.reset(info)
            per_agent = {a: {"obs": {k: [] for k in OBS_KEYS}, "state": [], "actions": [], "rewards": []}
                         for a in env.possible_agents}
            metrics = {}
            while env.agents:
                live = {a: obs[a] for a in env.agents}
                state = env.state()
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
                    data.add_episode(buf["obs"], buf["state"], buf["actions"], buf["rewards"], gamma)
            if progress is not None:
                progress(int(seed), metrics)
    finally:
        env.close()
    return data


def _batch(arrays: dict[str, np.ndarray], idx: np.ndarray) -> dict[str, torch.Tensor]:
    out = {k: torch.as_tensor(arrays[k][idx], dtype=torch.float32) for k in OBS_KEYS + ("state",)}
    out["voxels"] = out["voxels"] / 255.0
    return out


def behaviour_clone(policy, data: Dataset | dict[str, np.ndarray], *, epochs: int = 5, batch_size: int = 256,
                    learning_rate: float = 3e-4, value_coef: float = 0.5, fit_value: bool = True, seed: int = 0,
                    loss: str = "nll", refine_weight: float = 10.0,
                    log: Optional[Callable[[int, dict], None]] = None) -> list[dict]:
    """Fit ``policy`` (a :class:`~policies.policy.GraphMAPPOPolicy`) to the expert actions in ``data``.

    ``loss="nll"`` minimises ``-log pi(a | o)`` (primitive and refinement). ``loss="ce-mse"``
    minimises the primitive's cross-entropy plus ``refine_weight`` times the squared error of the
    expert primitive's refinement mean, which is what the deterministic controller flies; the
    Gaussian's ``log_std`` is left as it is. Why: at the campaign's ``log_std`` of -3 the refinement
    part of the NLL is about 20 nats with gradients ``1 / sigma^2`` = 400 times its error, so under
    gradient clipping the primitive's logits barely move (the primitive accuracy stays flat over
    epochs). With ``fit_value``, either adds ``value_coef`` times the MSE of the value head on
    ValueNorm-normalized returns. Returns per-epoch means of the losses and the primitive accuracy
    of the deterministic action.
    """
    if loss not in ("nll", "ce-mse"):
        raise ValueError(f"loss must be 'nll' or 'ce-mse', got {loss!r}")
    arrays = data.arrays() if isinstance(data, Dataset) else data
    n = len(arrays["actions"])
    if n == 0:
        raise ValueError("the dataset is empty")
    gen = np.random.default_rng(seed)
    optim = torch.optim.Adam(policy.parameters(), lr=learning_rate)
    returns = torch.as_tensor(arrays["returns"])
    if fit_value and policy.use_value_norm:
        policy.value_normalizer.update(returns)
    history = []
    policy.set_training_mode(True)
    for epoch in range(epochs):
        order = gen.permutation(n)
        sums = {"nll": 0.0, "primitive_ce": 0.0, "refine_mse": 0.0, "value_loss": 0.0, "primitive_accuracy": 0.0}
        for start in range(0, n, batch_size):
            idx = order[start:start + batch_size]
            obs = _batch(arrays, idx)
            actions = torch.as_tensor(arrays["actions"][idx])
            features = policy.extract_features(obs)
            latent_pi, latent_vf = policy.mlp_extractor(features)
            dist = policy._get_action_dist_from_latent(latent_pi)
            lp_d, lp_p = dist.log_prob_parts(actions)
            nll, ce = -(lp_d + lp_p).mean(), -lp_d.mean()
            mse = ((actions[:, 1:] - dist.refine_mean(dist.primitive_index(actions))) ** 2).sum(dim=-1).mean()
            total = nll if loss == "nll" else ce + refine_weight * mse
            if fit_value:
                target = returns[idx]
                if policy.use_value_norm:
                    target = policy.value_normalizer.normalize(target)
                value_loss = torch.nn.functional.mse_loss(policy.value_net(latent_vf).flatten(), target)
                total = total + value_coef * value_loss
                sums["value_loss"] += float(value_loss.detach()) * len(idx)
            optim.zero_grad()
            total.backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), 10.0)
            optim.step()
            with torch.no_grad():
                acc = (dist.distribution.probs.argmax(dim=1) == actions[:, 0].long()).float().mean()
            sums["nll"] += float(nll.detach()) * len(idx)
            sums["primitive_ce"] += float(ce.detach()) * len(idx)
            sums["refine_mse"] += float(mse.detach()) * len(idx)
            sums["primitive_accuracy"] += float(acc) * len(idx)
        row = {k: v / n for k, v in sums.items()}
        history.append(row)
        if log is not None:
            log(epoch, row)
    policy.set_training_mode(False)
    return history
