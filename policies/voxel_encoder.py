"""Lightweight CNN over the 3-channel y-z voxel projection (paper Sec. IV.B).

Layout (input ``(B, 3, 50, 100)``, shapes for the default widths)::

    MultiDilationBlock   3 -> 16   three parallel 3x3 convs (8 ch each), dilation 1/2/3,
                                   stride 2, concatenated, 1x1 fuse   -> (B, 16, 25, 50)
    SqueezeExcite                                                      -> (B, 16, 25, 50)
    3 x [DepthwiseSeparableResidual (stride 2) + SqueezeExcite]
                         16 -> 32                                      -> (B, 32, 13, 25)
                         32 -> 64                                      -> (B, 64,  7, 13)
                         64 -> 96                                      -> (B, 96,  4,  7)
    global average pool + Linear(96, out_dim) + ReLU                   -> (B, out_dim)   = m_i

About 34k parameters. Cost on one CPU thread is dominated by the stem (three convolutions over
25 x 50 outputs from a 3-channel input): roughly 0.8-1.0 ms for one UAV and 2.1-2.5 ms for a batch
of 6 (noisy 2-core machine); ``torch.jit.freeze(torch.jit.trace(enc.eval(), x))`` brings the batch of
6 to about 1.5 ms for inference-only use. The output ReLU follows SB3's ``NatureCNN`` convention.

Normalisation is ``GroupNorm`` (per sample), not ``BatchNorm``: PPO collects rollouts with the
policy in eval mode and optimises it in train mode, and BatchNorm would make the two differ
(importance ratio != 1 at the first epoch) and couple the samples of a minibatch. GroupNorm gives
the same output in both modes and keeps every sample independent of the rest of its batch.
"""

from __future__ import annotations

from typing import Sequence

import torch
from torch import nn

__all__ = ["VoxelEncoder", "MultiDilationBlock", "DepthwiseSeparableResidual", "SqueezeExcite"]


def _norm(channels: int) -> nn.GroupNorm:
    """GroupNorm with groups of 8 channels (fewer if C is not a multiple); per-sample, so batch independent."""
    groups = max(1, channels // 8)
    while channels % groups:
        groups -= 1
    return nn.GroupNorm(groups, channels)


class SqueezeExcite(nn.Module):
    """Channel attention (squeeze-and-excitation): ``x * sigmoid(W2 relu(W1 mean_hw(x)))``.

    :param channels: C; input and output ``(B, C, H, W)``.
    :param reduction: bottleneck ratio; the hidden width is ``max(4, C // reduction)``.
    """

    def __init__(self, channels: int, reduction: int = 4) -> None:
        super().__init__()
        hidden = max(4, channels // reduction)
        self.fc1 = nn.Linear(channels, hidden)
        self.fc2 = nn.Linear(hidden, channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, C, H, W) -> (B, C, H, W)``."""
        s = x.mean(dim=(2, 3))
        s = torch.sigmoid(self.fc2(torch.relu(self.fc1(s))))
        return x * s[:, :, None, None]


class MultiDilationBlock(nn.Module):
    """Parallel 3x3 convolutions with several dilations, concatenated, then a 1x1 fuse.

    Each branch has ``branch_channels`` outputs and padding equal to its dilation, so with
    ``stride`` s all branches give ``ceil(H / s) x ceil(W / s)`` maps.

    :param in_channels: input channels (3 for the voxel projection).
    :param branch_channels: outputs per dilation branch.
    :param out_channels: channels after the 1x1 fuse.
    :param dilations: one branch per entry (paper: 1, 2, 3).
    :param stride: stride of every branch (2 = a stride-2 stem, 4x fewer positions downstream).
    """

    def __init__(
        self,
        in_channels: int = 3,
        branch_channels: int = 8,
        out_channels: int = 24,
        dilations: Sequence[int] = (1, 2, 3),
        stride: int = 2,
    ) -> None:
        super().__init__()
        self.branches = nn.ModuleList(
            nn.Conv2d(in_channels, branch_channels, 3, stride=stride, padding=d, dilation=d, bias=False)
            for d in dilations
        )
        self.fuse = nn.Conv2d(branch_channels * len(dilations), out_channels, 1, bias=False)
        self.norm = _norm(out_channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, C_in, H, W) -> (B, C_out, ceil(H/s), ceil(W/s))``."""
        y = torch.cat([torch.relu_(b(x)) for b in self.branches], dim=1)
        return torch.relu_(self.norm(self.fuse(y)))


class DepthwiseSeparableResidual(nn.Module):
    """Residual block: ``relu(norm(pointwise(relu(norm(depthwise_s(x)))) + shortcut(x)))``.

    The depthwise conv is 3x3 with stride s; the shortcut is the identity, or (when the shape
    changes) a stride-s subsample followed by a 1x1 projection.

    :param in_channels: C_in.
    :param out_channels: C_out.
    :param stride: 2 halves the resolution (rounding up).
    """

    def __init__(self, in_channels: int, out_channels: int, stride: int = 2) -> None:
        super().__init__()
        self.depthwise = nn.Conv2d(in_channels, in_channels, 3, stride=stride, padding=1, groups=in_channels, bias=False)
        self.norm1 = _norm(in_channels)
        self.pointwise = nn.Conv2d(in_channels, out_channels, 1, bias=False)
        self.norm2 = _norm(out_channels)
        self.stride = stride
        # Shortcut: subsample then 1x1 projection. ``x[..., ::s, ::s]`` + 1x1 conv is the same map as a
        # strided 1x1 conv but about 2x faster on CPU (mkldnn's strided 1x1 path is slow here).
        self.shortcut: nn.Module | None = None
        if stride != 1 or in_channels != out_channels:
            self.shortcut = nn.Conv2d(in_channels, out_channels, 1, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, C_in, H, W) -> (B, C_out, ceil(H/s), ceil(W/s))``."""
        y = torch.relu_(self.norm1(self.depthwise(x)))
        y = self.pointwise(y)
        skip = x
        if self.stride != 1:
            skip = skip[:, :, :: self.stride, :: self.stride]
        if self.shortcut is not None:
            skip = self.shortcut(skip)
        # one norm on the sum (instead of one per branch) saves a GroupNorm call per block
        return torch.relu_(self.norm2(y + skip))


class VoxelEncoder(nn.Module):
    """Voxel-projection encoder giving the obstacle hidden state ``m_i`` (paper Sec. IV.B).

    :param in_channels: channels of the projection (3: depth, thickness, known fraction).
    :param out_dim: size of ``m_i``.
    :param stem_branch_channels: channels of each dilation branch of the stem.
    :param stem_channels: channels after the stem's 1x1 fuse.
    :param stage_channels: output channels of the three stride-2 residual stages.
    :param dilations: dilations of the stem branches.
    :param stem_stride: stride of the stem (2 by default: the stem then costs 4x less and every
        later stage runs on a quarter of the positions; 1 keeps the full 50 x 100 grid).
    :param se_reduction: squeeze-and-excitation bottleneck ratio.

    Input ``(B, 3, 50, 100)`` float in [0, 1] (any H, W work); output ``(B, out_dim)``.
    """

    def __init__(
        self,
        in_channels: int = 3,
        out_dim: int = 64,
        stem_branch_channels: int = 8,
        stem_channels: int = 16,
        stage_channels: Sequence[int] = (32, 64, 96),
        dilations: Sequence[int] = (1, 2, 3),
        stem_stride: int = 2,
        se_reduction: int = 4,
    ) -> None:
        super().__init__()
        self.in_channels = in_channels
        self.out_dim = out_dim
        self.stem = MultiDilationBlock(in_channels, stem_branch_channels, stem_channels, dilations, stem_stride)
        self.stem_se = SqueezeExcite(stem_channels, se_reduction)
        stages: list[nn.Module] = []
        c = stem_channels
        for c_out in stage_channels:
            stages += [DepthwiseSeparableResidual(c, c_out, stride=2), SqueezeExcite(c_out, se_reduction)]
            c = c_out
        self.stages = nn.Sequential(*stages)
        self.head = nn.Linear(c, out_dim)

    def forward(self, voxels: torch.Tensor) -> torch.Tensor:
        """``(B, 3, H, W) -> (B, out_dim)``; ``B`` may be any batch size >= 1."""
        if voxels.dim() != 4 or voxels.shape[1] != self.in_channels:
            raise ValueError(f"expected (B, {self.in_channels}, H, W) voxels, got {tuple(voxels.shape)}")
        # channels-last activations: mkldnn's convolutions (the 1x1 ones above all) run about 1.3-1.6x
        # faster forward and backward on this CPU; the weights and the result are unchanged
        x = self.stem_se(self.stem(voxels.contiguous(memory_format=torch.channels_last)))
        x = self.stages(x)
        return torch.relu(self.head(x.mean(dim=(2, 3))))
