"""Contact diagnostic (twenty-sixth session): per-episode contact ticks by kind, for one controller on one scenario.

usage: python contact_diagnostic.py SPEC SCENARIO FIRST LAST OUT.json ['{"mask": {...}, "attrs": {...}, "env": {...}}']

N = 6, full physics, two worker processes. Counts the (control tick, UAV) pairs in contact (what
``collision_rate_pct`` counts) split by obstacle / UAV / ground, the contacts whose decision had no clear primitive
(``boxed``: the controller's own mask, braked), and every boxed decision. ``mask`` replaces fields of the
controller's recorded ``MaskConfig``; ``attrs`` sets policy attributes (``{"guidance_size_weight": 0.0}``: no
size cue); ``env`` adds env keywords. A campaign tool, not part of the package.
"""
import json, sys, time, multiprocessing as mp
import numpy as np

def episode(args):
    spec, scenario, seed, env_kwargs, ctrl_attrs, ctrl_kwargs, mask = args
    import torch; torch.set_num_threads(1)
    from gym_uav_formation.controllers import make_controller, controller_env_kwargs, checked_act
    from gym_uav_formation.envs import FormationTrackingEnv
    ctrl = make_controller(spec, **ctrl_kwargs)
    if mask:
        import dataclasses
        ctrl = make_controller(spec, mask_config=dataclasses.replace(ctrl.mask_config, **mask), **ctrl_kwargs)
    for k, v in ctrl_attrs.items():
        setattr(ctrl.policy, k, v)
    kw = {**controller_env_kwargs(ctrl), **env_kwargs}
    env = FormationTrackingEnv(scenario, num_uavs=6, dynamics="pybullet", max_steps=400, **kw)
    obs, _ = env.reset(seed=seed)
    ctrl.reset({"env": env, "num_uavs": 6, "agents": list(env.agents), "scenario": scenario, "seed": seed, "dynamics": "pybullet"})
    fly = env.world.fly
    cnt = {"obstacle": 0, "uav": 0, "ground": 0, "any": 0, "boxed_at_contact": 0}
    events = []
    state = {}
    def wrapped(*a, **k):
        log = fly(*a, **k)
        live = env.alive[None]
        for name in ("obstacle", "uav", "ground"):
            cnt[name] += int((getattr(log, name) & live).sum())
        c = (log.any & live).any(axis=0)
        # count UAV-control-steps? metric counts (tick, uav) pairs
        cnt["any"] += int((log.any & live).sum())
        if c.any():
            boxed = state.get("boxed", np.zeros(6, bool))
            cnt["boxed_at_contact"] += int((c & boxed).sum())
            events.append({"step": env.steps, "uavs": np.flatnonzero(c).tolist(),
                           "obstacle": (log.obstacle & live).any(axis=0)[c].tolist(), "uav": (log.uav & live).any(axis=0)[c].tolist(),
                           "ground": (log.ground & live).any(axis=0)[c].tolist(), "boxed": boxed[c].tolist()})
        return log
    env.world.fly = wrapped
    while env.agents:
        live = {a: obs[a] for a in env.agents}
        act = checked_act(ctrl, live, env)
        b = np.zeros(6, bool)
        if getattr(ctrl, "_boxed", None) is not None:
            b[[env.agent_index[a] for a in live]] = ctrl._boxed
        state["boxed"] = b
        state["nboxed"] = state.get("nboxed", 0) + int(b.sum())
        obs, *_ = env.step(act)
    m = env.episode_metrics()
    env.close()
    return {"seed": seed, "tracking": m["tracking_error_m"], "alive": m["alive_pct"], "col": m["collision_rate_pct"],
            "uavdist": m.get("mean_uav_distance_m"), "counts": cnt, "events": events, "nboxed": state.get("nboxed", 0)}

if __name__ == "__main__":
    spec, scenario, lo, hi, out = sys.argv[1:6]
    extra = json.loads(sys.argv[6]) if len(sys.argv) > 6 else {}
    jobs = [(spec, scenario, s, extra.get("env", {}), extra.get("attrs", {}), extra.get("ctrl", {}), extra.get("mask", {})) for s in range(int(lo), int(hi))]
    t0 = time.time()
    with mp.get_context("spawn").Pool(2) as pool:
        res = pool.map(episode, jobs, chunksize=1)
    json.dump(res, open(out, "w"))
    tot = {k: sum(r["counts"][k] for r in res) for k in res[0]["counts"]}
    print(spec, scenario, lo, hi, extra, f"{time.time()-t0:.0f}s")
    print(" tracking %.3f alive %.2f col %.4f uavdist %.2f" % (np.mean([r["tracking"] for r in res]), np.mean([r["alive"] for r in res]),
          np.mean([r["col"] for r in res]), np.mean([r["uavdist"] for r in res])), tot, "boxed decisions", sum(r["nboxed"] for r in res), "episodes with contact", sum(r["counts"]["any"] > 0 for r in res))
