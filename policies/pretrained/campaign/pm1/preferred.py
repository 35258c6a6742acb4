"""The shipped controller with a preferred mask margin (`pm1`, twenty-eighth session; `preregistration.md`).

Among the primitives its mask allows at the trained margin, a row keeps only those also clear at the wider
``preferred_margin`` where there is at least one. Boxed-in rows, the fallback and the brake stay as the shipped
controller decides them. A campaign tool, not part of the package: specs
``policies.pretrained.campaign.pm1.preferred:p050`` and ``...:p070`` (or ``preferred`` with ``preferred_margin=``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from gym_uav_formation.action_mask import primitive_clearances
from policies.controllers import PolicyController, load_pretrained


class PreferredMarginController(PolicyController):
    """:class:`PolicyController` whose mask prefers the primitives clear at ``preferred_margin``."""

    preferred_margin: float = 0.5

    def _masks(self, observations: dict, agents: list[str], batch: dict[str, torch.Tensor]) -> torch.Tensor:
        rows = super()._masks(observations, agents, batch).numpy().astype(bool)
        if not self.brake:
            raise RuntimeError("the preferred tier is defined on the braking controller's clearances")
        wide = dataclasses.replace(self._mask_kwargs["config"], margin=self.preferred_margin)
        clear = primitive_clearances(batch["self"][:, :3].numpy(), batch["voxels"].numpy(), batch["nodes"].numpy(),
                                     batch["mask"].numpy(), **{**self._mask_kwargs, "config": wide})
        pref = rows & (clear > 0)
        use = pref.any(axis=1) & ~self._boxed
        rows[use] = pref[use]
        self.preferred_rows = int(use.sum())
        return torch.as_tensor(rows.astype(np.int8))


def preferred(preferred_margin: float = 0.5, **kwargs) -> PreferredMarginController:
    """The shipped controller (``load_pretrained(**kwargs)``) with the preferred tier at ``preferred_margin`` [m]."""
    ctrl = load_pretrained(**kwargs)
    if not preferred_margin > ctrl.mask_config.margin:
        raise ValueError(f"preferred_margin must exceed the mask's {ctrl.mask_config.margin} m, got {preferred_margin!r}")
    ctrl.__class__ = PreferredMarginController
    ctrl.preferred_margin = float(preferred_margin)
    ctrl.name = f"mappo preferred {preferred_margin}"
    return ctrl


def p050(**kwargs) -> PreferredMarginController:
    return preferred(0.5, **kwargs)


def p070(**kwargs) -> PreferredMarginController:
    return preferred(0.7, **kwargs)
