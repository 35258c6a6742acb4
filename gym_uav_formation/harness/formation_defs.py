"""The Fig. 7 experiment: how the formation definition changes the cost of a formation switch.

Each of the four definitions of :mod:`gym_uav_formation.formation.definitions` leaves a
different set of transformations of the template free, so it prescribes a different
configuration for the same swarm. :func:`desired_configuration` computes the configuration
nearest the current positions (least squares) that has *zero* error under the definition:

=============  ==========================================  ==================================
definition     free (invariance)                           prescribed slots
=============  ==========================================  ==================================
position       nothing                                     ``target + o_i``
displacement   translation                                 ``anchor + (o_i - mean o)``
distance       translation, rotation, reflection           ``anchor + R (o_i - mean o)``,
                                                           ``R`` orthogonal Procrustes fit
graph          translation, rotation, reflection, scale    ``anchor + s R (o_i - mean o)``,
                                                           ``s`` clipped to ``scale_range``
=============  ==========================================  ==================================

The fits ``R`` and ``s`` are restricted to the horizontal plane (rotations about the vertical
axis and their mirror images): the definitions would also let a planar formation tilt, and
following the swarm's small altitude differences that tilt grows until UAVs hit the ground.

``anchor`` is where the formation's centroid should go: the target for ``position`` (the
definition pins it there); for the others, which leave the translation free, the current
centroid moved a fraction ``centroid_gain`` of the way to the target each decision (the
tracking task still asks the centroid to follow the target). :class:`DefinitionController`
flies every UAV to its slot one decision ahead (through the baselines' planner search,
:class:`gym_uav_formation.baselines.common.PrimitiveMapper`), ignoring obstacles, so the run
uses an obstacle-free field by default. Slots keep their labels (no reassignment).

:func:`run_formation_defs` flies the ``switching`` scenario (square, arrow at 20 s, line at 40 s)
with each definition and reports the mean total path length of the swarm and the formation error
(the env's graph-Laplacian %, a shape-only measure that treats every definition alike).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from gym_uav_formation.baselines.common import target_ahead
from gym_uav_formation.formation.definitions import DEFINITIONS
from gym_uav_formation.harness.evaluate import EvalConfig, Job, run_jobs

__all__ = ["DEFINITION_NAMES", "desired_configuration", "DefinitionController", "formation_defs_configs",
           "run_formation_defs", "FORMATION_DEFS_COLUMNS"]

DEFINITION_NAMES = ("position", "displacement", "distance", "graph")
SPEC = "gym_uav_formation.harness.formation_defs:DefinitionController"

#: metric key -> column header of the formation-definition table.
FORMATION_DEFS_COLUMNS = {"total_path_length_m": "Total path (m)", "path_length_m": "Path per UAV (m)",
                          "formation_error_pct": "For. Err. (%)", "tracking_error_m": "Tra. Err. (m)"}


def _procrustes(centred_template: np.ndarray, centred_positions: np.ndarray) -> tuple[np.ndarray, float]:
    """Horizontal orthogonal ``R`` (3, 3) and scale ``s`` minimizing ``||s O R^T - P||`` over the x-y plane.

    ``R`` rotates about the vertical axis or mirrors in it (reflections allowed); z is kept.
    """
    h = centred_template[:, :2].T @ centred_positions[:, :2]  # (2, 2)
    u, sig, vt = np.linalg.svd(h)
    rot = np.eye(3)
    rot[:2, :2] = (u @ vt).T
    norm = float(np.sum(centred_template[:, :2] ** 2))
    scale = float(sig.sum() / norm) if norm > 1e-12 else 1.0
    return rot, scale


def desired_configuration(definition: str, positions: np.ndarray, template: np.ndarray, target: np.ndarray,
                          anchor: Optional[np.ndarray] = None, scale_range: tuple[float, float] = (0.5, 2.0)) -> np.ndarray:
    """The zero-error configuration of ``definition`` nearest ``positions`` (N, 3), see the module table.

    ``anchor`` (3,) is the centroid to place it at (default the current centroid) for the
    translation-free definitions; ``position`` always uses ``target + template``.
    """
    key = str(definition).strip().lower()
    if key not in DEFINITIONS:
        raise ValueError(f"unknown formation definition {definition!r}; known: {sorted(DEFINITIONS)}")
    key = "graph" if key == "laplacian" else key
    p = np.asarray(positions, float)
    o = np.asarray(template, float)
    if key == "position":
        return np.asarray(target, float) + o
    anchor = p.mean(axis=0) if anchor is None else np.asarray(anchor, float)
    oc = o - o.mean(axis=0)
    if key == "displacement" or len(p) < 2:
        return anchor + oc
    rot, scale = _procrustes(oc, p - p.mean(axis=0))
    if key == "distance":
        scale = 1.0
    else:
        scale = float(np.clip(scale, *scale_range))
    return anchor + scale * oc @ rot.T


class DefinitionController:
    """Fly every UAV to the slot its formation definition prescribes one decision ahead.

    Privileged: reads the UAV positions, the target estimate and the scheduled template from
    ``env_info["env"]``. The goal velocity is the estimated target velocity.

    Args:
        definition: ``"position" | "displacement" | "distance" | "graph"``.
        centroid_gain: fraction of the centroid-to-target offset closed per decision (translation-free definitions).
        scale_range: allowed scale of the graph definition's fit.
    """

    def __init__(self, definition: str = "graph", centroid_gain: float = 0.5,
                 scale_range: tuple[float, float] = (0.5, 2.0)) -> None:
        key = str(definition).strip().lower()
        if key not in DEFINITIONS:
            raise ValueError(f"unknown formation definition {definition!r}; known: {sorted(DEFINITIONS)}")
        self.definition, self.centroid_gain, self.scale_range = key, float(centroid_gain), tuple(scale_range)
        self.name = f"{key}-definition"
        self.env = None
        self.mapper = None

    def reset(self, env_info: dict) -> None:
        from gym_uav_formation.baselines.common import PrimitiveMapper, require_env

        self.env = require_env(env_info, type(self).__name__)
        self.mapper = PrimitiveMapper(self.env)

    def goals(self) -> tuple[np.ndarray, np.ndarray]:
        """World-frame goal positions and velocities (N, 3) one decision ahead, for every UAV."""
        env = self.env
        dt = env.decision_period
        pos = env.world.state.pos
        t_next, t_vel, template = target_ahead(env)
        live = env.alive
        centroid = pos[live].mean(axis=0) + dt * t_vel
        anchor = centroid + self.centroid_gain * (t_next - centroid)
        goal = pos.copy()
        goal[live] = desired_configuration(self.definition, pos[live] + dt * t_vel, template[live], t_next, anchor,
                                           self.scale_range)
        return goal, np.broadcast_to(t_vel, pos.shape).copy()

    def act(self, observations: dict) -> dict:
        from gym_uav_formation.baselines.common import actions_for

        if self.env is None:
            raise ValueError("DefinitionController needs reset(env_info) with env_info['env']")
        goal, vel = self.goals()
        index, refine = self.mapper(goal, vel)
        return actions_for(list(observations), self.env, index, refine)


def formation_defs_configs(seeds: Sequence[int] = (0, 1, 2), scenario: str = "switching", dynamics: str = "pybullet",
                           max_steps: int = 120, definitions: Sequence[str] = DEFINITION_NAMES,
                           num_uavs: Optional[int] = None, env_kwargs: Optional[dict] = None) -> list[EvalConfig]:
    """One :class:`EvalConfig` per definition (obstacle-free and without sensing unless ``env_kwargs`` say otherwise)."""
    kw = {"obstacles": "none", "sensing": None, **(env_kwargs or {})}
    return [EvalConfig(scenario=scenario, controller=SPEC, seeds=list(seeds), num_uavs=num_uavs, dynamics=dynamics,
                       max_steps=max_steps,
                       env_kwargs=dict(kw), controller_kwargs={"definition": d}, label=d) for d in definitions]


def run_formation_defs(configs: Sequence[EvalConfig], out: Optional[str | Path] = None, workers: Optional[int] = None,
                       progress: bool = True) -> dict[str, Any]:
    """Run the configs; with ``out``, write ``formation_defs.{md,csv,provenance.json,png}`` there.

    Returns ``{"rows": table rows, "results": {definition: [episode results]}, "files": {...}}``;
    ``total_path_length_m`` (sum over UAVs) is added to each episode's metrics.
    """
    from gym_uav_formation.harness.figures import bar_chart
    from gym_uav_formation.harness.tables import table_rows, write_table

    jobs = [Job(c, s) for c in configs for s in c.seeds]
    n = workers if workers is not None else configs[0].resolved_workers(len(jobs))
    flat = run_jobs(jobs, n, progress, desc="formation definitions")
    results: dict[str, list[dict]] = {c.label: [] for c in configs}
    for job, r in zip(jobs, flat):
        r["metrics"]["total_path_length_m"] = float(np.sum(r["metrics"]["path_length_per_uav_m"]))
        results[job.config.label].append(r)
    rows = table_rows(results, FORMATION_DEFS_COLUMNS)
    files: dict[str, Path] = {}
    if out is not None:
        out = Path(out)
        files = write_table(out / "formation_defs", {configs[0].scenario: rows}, list(configs), FORMATION_DEFS_COLUMNS,
                            label="definition", title="Formation definitions during a formation switch (Fig. 7)")
        metrics = {FORMATION_DEFS_COLUMNS[k]: ([r[k]["mean"] for r in rows], [r[k]["std"] for r in rows])
                   for k in ("total_path_length_m", "formation_error_pct")}
        files["figure"] = bar_chart(out / "formation_defs.png", [r["name"] for r in rows], metrics,
                                    title=f"formation definitions, {configs[0].scenario}, {len(configs[0].seeds)} seeds",
                                    xlabel="formation definition")
    return {"rows": rows, "results": results, "files": files}
