"""VoxelEncoder (paper IV.B) and ConflictAwareGAT (paper IV.D, eq. 6-7)."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from policies.graph_attention import ConflictAwareAttentionLayer, ConflictAwareGAT, pairwise_edges  # noqa: E402
from policies.voxel_encoder import VoxelEncoder  # noqa: E402

torch.set_num_threads(1)


# ----------------------------------------------------------------------------- VoxelEncoder
@pytest.fixture(scope="module")
def encoder() -> VoxelEncoder:
    torch.manual_seed(0)
    return VoxelEncoder(out_dim=64)


def test_encoder_shape_and_finite(encoder: VoxelEncoder) -> None:
    x = torch.rand(5, 3, 50, 100)
    y = encoder(x)
    assert y.shape == (5, 64)
    assert torch.isfinite(y).all()
    assert encoder(torch.zeros(1, 3, 50, 100)).shape == (1, 64)
    with pytest.raises(ValueError):
        encoder(torch.rand(2, 4, 50, 100))


def test_encoder_gradient_reaches_every_parameter(encoder: VoxelEncoder) -> None:
    encoder.zero_grad()
    y = encoder(torch.rand(4, 3, 50, 100))
    (y * torch.randn_like(y)).sum().backward()
    for name, p in encoder.named_parameters():
        assert p.grad is not None, name
        assert torch.isfinite(p.grad).all(), name
        assert p.grad.abs().sum() > 0, name


def test_encoder_distinguishes_inputs(encoder: VoxelEncoder) -> None:
    torch.manual_seed(1)
    a, b = torch.rand(1, 3, 50, 100), torch.rand(1, 3, 50, 100)
    free = torch.zeros(1, 3, 50, 100)
    wall = free.clone()
    wall[:, :, 10:40, 30:60] = 1.0
    with torch.no_grad():
        assert not torch.allclose(encoder(a), encoder(b))
        assert not torch.allclose(encoder(free), encoder(wall))


@pytest.mark.parametrize("train_mode", [False, True])
def test_encoder_batch_independence(encoder: VoxelEncoder, train_mode: bool) -> None:
    encoder.train(train_mode)
    try:
        x = torch.rand(6, 3, 50, 100)
        with torch.no_grad():
            full = encoder(x)
            alone = torch.cat([encoder(x[i : i + 1]) for i in range(6)])
            other = x.clone()
            other[1:] = torch.rand(5, 3, 50, 100)
            swapped = encoder(other)
        torch.testing.assert_close(full, alone, atol=1e-5, rtol=1e-4)
        torch.testing.assert_close(full[0], swapped[0], atol=1e-5, rtol=1e-4)
    finally:
        encoder.eval()


# ----------------------------------------------------------------------------- GAT helpers
def make_graph(b: int, m: int, n_real: list[int], seed: int = 0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Agent-centred graphs like the env's: row 0 = self at the origin, padded rows zero."""
    g = torch.Generator().manual_seed(seed)
    nodes = torch.zeros(b, m, 10)
    mask = torch.zeros(b, m)
    for i, n in enumerate(n_real):
        pos = torch.randn(n, 3, generator=g) * 2.0
        pos = pos - pos[0]
        nodes[i, :n, :3] = pos
        nodes[i, :n, 3:9] = torch.randn(n, 6, generator=g)
        nodes[i, :n, 9] = torch.rand(n, generator=g)
        mask[i, :n] = 1.0
    edges = nodes[..., :3].norm(dim=-1) * mask
    return nodes, edges, mask


@pytest.fixture(scope="module")
def gat() -> ConflictAwareGAT:
    torch.manual_seed(0)
    return ConflictAwareGAT(node_dim=10, hidden_dim=64, num_layers=2, heads=4).eval()


def test_gat_shape_finite_and_attention(gat: ConflictAwareGAT) -> None:
    nodes, edges, mask = make_graph(3, 8, [8, 5, 1])
    out, att = gat(nodes, edges, mask, return_attention=True)
    assert out.shape == (3, 64) and torch.isfinite(out).all()
    assert len(att) == 2
    for a in att:
        assert a.shape == (3, 4, 8, 8)
        assert torch.isfinite(a).all()
        # real rows with real neighbours sum to 1; self and padded columns get no weight
        torch.testing.assert_close(a[0].sum(-1), torch.ones(4, 8))
        torch.testing.assert_close(a[1, :, :5].sum(-1), torch.ones(4, 5))
        assert (a[1, :, :, 5:] == 0).all()
        assert (torch.diagonal(a, dim1=-2, dim2=-1) == 0).all()
        assert (a[2] == 0).all()  # the lone agent has no neighbour


def test_pairwise_edges_match_distances() -> None:
    nodes, edges, mask = make_graph(2, 6, [6, 6])
    e = pairwise_edges(nodes, edges)
    pos = nodes[..., :3]
    torch.testing.assert_close(e, torch.cdist(pos, pos), atol=1e-5, rtol=1e-5)


def test_gat_neighbour_permutation_invariance(gat: ConflictAwareGAT) -> None:
    nodes, edges, mask = make_graph(2, 10, [10, 7], seed=3)
    perm = torch.cat([torch.zeros(1, dtype=torch.long), 1 + torch.randperm(9, generator=torch.Generator().manual_seed(5))])
    with torch.no_grad():
        a = gat(nodes, edges, mask)
        b = gat(nodes[:, perm], edges[:, perm], mask[:, perm])
    torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)


def test_gat_padding_has_no_effect(gat: ConflictAwareGAT) -> None:
    nodes, edges, mask = make_graph(2, 8, [5, 3], seed=7)
    with torch.no_grad():
        ref = gat(nodes, edges, mask)
        junk_nodes, junk_edges = nodes.clone(), edges.clone()
        pad = mask == 0
        junk_nodes[pad] = torch.randn(int(pad.sum()), 10) * 100.0
        junk_nodes[0, 6, 2] = float("nan")
        junk_edges[pad] = 1e3
        torch.testing.assert_close(gat(junk_nodes, junk_edges, mask), ref)
        # extra padding rows
        big_nodes = torch.cat([nodes, torch.zeros(2, 8, 10)], dim=1)
        big = gat(big_nodes, torch.cat([edges, torch.zeros(2, 8)], 1), torch.cat([mask, torch.zeros(2, 8)], 1))
        torch.testing.assert_close(big, ref, atol=1e-5, rtol=1e-5)
        # no padding at all == the same graph trimmed to its real rows
        trimmed = gat(nodes[1:, :3], edges[1:, :3], mask[1:, :3])
        torch.testing.assert_close(trimmed, ref[1:], atol=1e-5, rtol=1e-5)


def test_gat_fully_padded_entry_is_finite(gat: ConflictAwareGAT) -> None:
    nodes, edges, mask = make_graph(2, 6, [6, 1])
    mask[1] = 0.0
    nodes.requires_grad_(True)
    out = gat(nodes, edges, mask)
    assert torch.isfinite(out).all()
    assert (out[1] == 0).all()
    out.sum().backward()
    assert torch.isfinite(nodes.grad).all()


def test_gat_variable_number_of_agents(gat: ConflictAwareGAT) -> None:
    for m in (4, 16):
        nodes, edges, mask = make_graph(2, m, [m, m // 2], seed=m)
        out = gat(nodes, edges, mask)
        assert out.shape == (2, 64) and torch.isfinite(out).all()


def test_gat_gradients_finite_everywhere() -> None:
    torch.manual_seed(2)
    model = ConflictAwareGAT(learnable_beta=True)
    nodes, edges, mask = make_graph(3, 6, [6, 4, 2], seed=11)
    nodes.requires_grad_(True)
    out = model(nodes, edges, mask)
    (out * torch.randn_like(out)).sum().backward()
    assert torch.isfinite(nodes.grad).all()
    for name, p in model.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all(), name
        assert p.grad.abs().sum() > 0, name
    assert {n for n, _ in model.named_parameters() if n.endswith("beta")} == {"layers.0.beta", "layers.1.beta"}


def test_beta_adds_exactly_beta_kappa_to_logits() -> None:
    """With the same weights, log(alpha_ij / alpha_il) moves by beta * (kappa_j - kappa_l)."""
    torch.manual_seed(4)
    layer = ConflictAwareAttentionLayer(10, 32, heads=2, beta=0.7)
    nodes, edges, mask = make_graph(1, 6, [6], seed=2)
    e = pairwise_edges(nodes, edges)
    kappa = nodes[..., 9]
    valid = mask > 0
    with torch.no_grad():
        _, a_beta = layer(nodes, e, kappa, valid)
        layer.beta.fill_(0.0)
        _, a_zero = layer(nodes, e, kappa, valid)
    # query row 0, neighbours j = 1..5
    lr_beta = torch.log(a_beta[0, :, 0, 1:]) - torch.log(a_beta[0, :, 0, 1:2])
    lr_zero = torch.log(a_zero[0, :, 0, 1:]) - torch.log(a_zero[0, :, 0, 1:2])
    expected = 0.7 * (kappa[0, 1:] - kappa[0, 1])
    torch.testing.assert_close(lr_beta - lr_zero, expected.expand_as(lr_beta), atol=1e-5, rtol=1e-4)


@pytest.mark.parametrize("beta", [0.5, 0.0])
def test_raising_kappa_raises_attention_only_through_beta(beta: float) -> None:
    """kappa_j is also a node feature; zero its column in W_q/W_k so it acts only through beta."""
    torch.manual_seed(6)
    model = ConflictAwareGAT(beta=beta)
    with torch.no_grad():
        model.layers[0].w_k.weight[:, 9] = 0.0
        model.layers[0].w_q.weight[:, 9] = 0.0
    nodes, edges, mask = make_graph(1, 6, [6], seed=9)
    hot = nodes.clone()
    hot[0, 3, 9] += 0.8
    with torch.no_grad():
        _, a = model(nodes, edges, mask, return_attention=True)
        _, b = model(hot, edges, mask, return_attention=True)
    before, after = a[0][0, :, 0, 3], b[0][0, :, 0, 3]  # layer 1, every head, alpha_{0,3}
    if beta > 0:
        assert (after > before).all()
    else:
        torch.testing.assert_close(after, before)
