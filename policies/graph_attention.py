"""Conflict-aware graph attention over the agent-centred neighbour graph (paper Sec. IV.D, eq. 6-7).

One layer updates every node ``i`` of the graph::

    f'_i     = W_s f_i + sum_{j != i, j real} alpha_ij W_v f_j                       (6)
    alpha_ij = softmax_j( (W_q f_i)^T (W_k f_j + W_e e_ij) / sqrt(c) + beta * kappa_j )  (7)

Design choices (all documented here so the lead can change them in one place):

- **Every node is updated, with pairwise edges.** The observation is centred on agent 0 (row 0),
  and ``edges`` holds ``e_0j = ||p_j - p_0||``. Rows ``k > 0`` need ``e_kj = ||p_j - p_k||``; it is
  exact to derive it from the relative positions in ``nodes[..., 0:3]`` (``p_kj = p_0j - p_0k``; the
  heading rotation the env applies preserves distances). Row 0 uses the supplied ``edges`` as is.
  Updating all nodes is what makes stacking layers meaningful (layer 2 of the self node reads
  neighbour embeddings that already aggregated *their* neighbours); only row 0 is returned as ``n_i``.
- **Self excluded from the softmax.** ``W_s f_i`` already carries node ``i``'s own features, so the
  sum runs over the other real nodes. A node with no real neighbour aggregates zero (no NaN).
- **kappa** is read from the *raw* input ``nodes[..., 9]`` (eq. 5, in [0, 1]) and the same
  ``beta * kappa_j`` bias is added in every layer and every head. ``beta`` is one scalar, 0.5 by
  default, optionally a learnable parameter.
- **Multi-head:** ``heads`` heads of width ``c = hidden_dim // heads`` each, **concatenated**
  back to ``hidden_dim``; ``sqrt(c)`` uses the per-head width. ``W_e`` maps the scalar edge to each
  head's key space (no bias: a constant key offset cancels in the softmax).
- **Between layers:** ``h <- LayerNorm(f')`` then ELU; from the second layer on (same width) also
  an identity residual ``h <- h + ELU(LayerNorm(f'))``.
- **Padding:** padded rows are zeroed on entry (so NaN or garbage there cannot leak), never serve as
  keys or values, and their outputs are zeroed after each layer. A batch entry that is all padding
  gives an all-zero, finite ``n_i``.
"""

from __future__ import annotations

import math
from typing import Union

import torch
from torch import nn

__all__ = ["ConflictAwareAttentionLayer", "ConflictAwareGAT", "pairwise_edges", "real_rows"]

KAPPA_INDEX = 9  # column of kappa_j in the env's node features [p_ij (3), v_j (3), grad f_j (3), kappa_j]


def real_rows(mask: torch.Tensor) -> int:
    """Rows up to the last real one in any batch entry (at least 1).

    Padded rows never act as keys or values and their outputs are zeroed, so dropping the all-padding
    tail gives the same self embedding exactly; at N = 6 it shrinks the 16-row graph to 6 rows.
    """
    real = (mask > 0).any(dim=0).nonzero()
    return max(1, int(real[-1]) + 1) if real.numel() else 1


def pairwise_edges(nodes: torch.Tensor, edges: torch.Tensor) -> torch.Tensor:
    """Edge matrix ``E[b, k, j] = ||p_j - p_k||`` from the agent-centred positions ``nodes[..., :3]``.

    :param nodes: ``(B, M, D)``, columns 0..2 = ``p_0j`` (position of node j relative to the agent).
    :param edges: ``(B, M)``, ``e_0j`` as supplied by the env; copied into row 0 unchanged.
    :return: ``(B, M, M)``.
    """
    pos = nodes[..., :3]
    diff = pos[:, None, :, :] - pos[:, :, None, :]  # (B, k, j, 3) = p_j - p_k
    # sqrt of (sum + 0) has an infinite gradient at 0 (the diagonal): guard it
    sq = (diff * diff).sum(-1)
    dist = torch.where(sq > 0, sq.clamp_min(1e-12).sqrt(), torch.zeros_like(sq))
    dist = dist.clone()
    dist[:, 0, :] = edges
    return dist


class ConflictAwareAttentionLayer(nn.Module):
    """One multi-head conflict-aware attention layer (eq. 6-7).

    :param in_dim: width of the input node features.
    :param out_dim: width of the output (``heads * c``).
    :param heads: number of heads (concatenated).
    :param beta: weight of ``kappa_j`` in the attention logits.
    :param learnable_beta: make ``beta`` a trainable parameter (initialised at ``beta``).
    """

    def __init__(self, in_dim: int, out_dim: int, heads: int = 4, beta: float = 0.5, learnable_beta: bool = False) -> None:
        super().__init__()
        if out_dim % heads:
            raise ValueError(f"out_dim {out_dim} must be divisible by heads {heads}")
        self.in_dim, self.out_dim, self.heads = in_dim, out_dim, heads
        self.head_dim = out_dim // heads
        self.w_s = nn.Linear(in_dim, out_dim)
        self.w_q = nn.Linear(in_dim, out_dim, bias=False)
        self.w_k = nn.Linear(in_dim, out_dim, bias=False)
        self.w_v = nn.Linear(in_dim, out_dim, bias=False)
        self.w_e = nn.Linear(1, out_dim, bias=False)
        beta_t = torch.tensor(float(beta))
        if learnable_beta:
            self.beta: Union[nn.Parameter, torch.Tensor] = nn.Parameter(beta_t)
        else:
            self.register_buffer("beta", beta_t)

    def forward(
        self, x: torch.Tensor, edges: torch.Tensor, kappa: torch.Tensor, mask: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Update every node.

        :param x: ``(B, M, in_dim)`` node features (padded rows should be zero).
        :param edges: ``(B, M, M)`` scalar edge features ``e_ij`` (row i = query node).
        :param kappa: ``(B, M)`` conflict intensity of each node.
        :param mask: ``(B, M)`` bool, True = real node.
        :return: ``(B, M, out_dim)`` updated features (padded rows 0) and the attention
            ``(B, heads, M, M)`` (``alpha[b, h, i, j]``; rows of real nodes sum to 1 over real
            ``j != i``; rows of padded nodes, and of nodes with no real neighbour, are all zero).
        """
        b, m, _ = x.shape
        h, c = self.heads, self.head_dim
        q = self.w_q(x).view(b, m, h, c).transpose(1, 2)  # (B, H, M, c)
        k = self.w_k(x).view(b, m, h, c).transpose(1, 2)  # (B, H, M, c)
        v = self.w_v(x).view(b, m, h, c).transpose(1, 2)  # (B, H, M, c)
        e = self.w_e.weight.view(h, c)  # W_e e_ij = e_ij * w_e
        # (W_q f_i)^T (W_k f_j + W_e e_ij) = q_i.k_j + e_ij (q_i.w_e)
        logits = q @ k.transpose(-1, -2) + edges[:, None, :, :] * (q @ e[None, :, :, None])  # (B, H, M, M)
        logits = logits / math.sqrt(c) + self.beta * kappa[:, None, None, :]
        eye = torch.eye(m, dtype=torch.bool, device=x.device)
        valid = mask[:, :, None] & mask[:, None, :] & ~eye[None]  # (B, M_i, M_j): i, j real and j != i
        valid = valid[:, None]  # (B, 1, M, M)
        logits = logits.masked_fill(~valid, torch.finfo(logits.dtype).min)
        # masked entries get exp(min - max) = 0; rows with no valid key would be uniform, so zero them
        alpha = torch.softmax(logits, dim=-1) * valid
        agg = (alpha @ v).transpose(1, 2).reshape(b, m, h * c)
        out = (self.w_s(x) + agg) * mask[..., None]
        return out, alpha


class ConflictAwareGAT(nn.Module):
    """Stack of :class:`ConflictAwareAttentionLayer` returning the self-node embedding ``n_i``.

    :param node_dim: width of the raw node features (10 in the env).
    :param hidden_dim: width of every layer's output and of ``n_i``.
    :param num_layers: number of stacked layers (default 2).
    :param heads: attention heads per layer (concatenated).
    :param beta: weight of ``kappa_j`` in eq. 7.
    :param learnable_beta: train ``beta`` (one scalar per layer).
    :param kappa_index: column of ``kappa`` in ``nodes``.
    :param edge_scale: edges are divided by this before use (metres -> O(1) units).

    Works for any number of rows M (4, 16, ...) with the same weights.
    """

    def __init__(
        self,
        node_dim: int = 10,
        hidden_dim: int = 64,
        num_layers: int = 2,
        heads: int = 4,
        beta: float = 0.5,
        learnable_beta: bool = False,
        kappa_index: int = KAPPA_INDEX,
        edge_scale: float = 1.0,
    ) -> None:
        super().__init__()
        if num_layers < 1:
            raise ValueError("num_layers must be >= 1")
        self.node_dim, self.hidden_dim, self.kappa_index = node_dim, hidden_dim, kappa_index
        self.edge_scale = float(edge_scale)
        self.layers = nn.ModuleList(
            ConflictAwareAttentionLayer(node_dim if i == 0 else hidden_dim, hidden_dim, heads, beta, learnable_beta)
            for i in range(num_layers)
        )
        self.norms = nn.ModuleList(nn.LayerNorm(hidden_dim) for _ in range(num_layers))
        self.out_dim = hidden_dim

    def node_embeddings(
        self,
        nodes: torch.Tensor,
        edges: torch.Tensor,
        mask: torch.Tensor,
        return_attention: bool = False,
    ) -> Union[torch.Tensor, tuple[torch.Tensor, list[torch.Tensor]]]:
        """Embeddings of every node (e.g. for a mean-pooled critic).

        :param nodes: ``(B, M, node_dim)``.
        :param edges: ``(B, M)`` distances from the agent (row 0) to node j.
        :param mask: ``(B, M)`` float or bool, nonzero = real row.
        :return: ``(B, M, hidden_dim)`` (padded rows 0), plus the per-layer attention
            ``[(B, heads, M, M)] * num_layers`` if ``return_attention``.
        """
        valid = mask > 0 if mask.dtype != torch.bool else mask
        nodes = torch.where(valid[..., None], nodes, torch.zeros((), dtype=nodes.dtype, device=nodes.device))
        edges = torch.where(valid, edges, torch.zeros((), dtype=edges.dtype, device=edges.device))
        kappa = nodes[..., self.kappa_index]
        e = pairwise_edges(nodes, edges) / self.edge_scale
        fmask = valid.to(nodes.dtype)[..., None]
        x = nodes
        attentions: list[torch.Tensor] = []
        for i, (layer, norm) in enumerate(zip(self.layers, self.norms)):
            y, alpha = layer(x, e, kappa, valid)
            y = nn.functional.elu(norm(y))
            x = (x + y if i > 0 else y) * fmask
            attentions.append(alpha)
        if return_attention:
            return x, attentions
        return x

    def forward(
        self,
        nodes: torch.Tensor,
        edges: torch.Tensor,
        mask: torch.Tensor,
        return_attention: bool = False,
    ) -> Union[torch.Tensor, tuple[torch.Tensor, list[torch.Tensor]]]:
        """Self-node embedding ``n_i = h[:, 0]``: ``(B, hidden_dim)`` (plus attention, see
        :meth:`node_embeddings`)."""
        if return_attention:
            x, att = self.node_embeddings(nodes, edges, mask, return_attention=True)  # type: ignore[misc]
            return x[:, 0], att
        # a traced graph would bake the trimmed size in as a constant: keep every row when tracing
        m = nodes.shape[1] if torch.jit.is_tracing() else real_rows(mask)
        return self.node_embeddings(nodes[:, :m], edges[:, :m], mask[:, :m])[:, 0]  # type: ignore[index]
