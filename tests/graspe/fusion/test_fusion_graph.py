"""Properties of the reliability-aware feature graph (Eq. 7, 8; Lemmas 1, 2) and the graph layers."""

from __future__ import annotations

import math

import pytest
import torch
from torch_geometric.nn import DenseGATConv, DenseGCNConv, GATConv, GCNConv
from torch_geometric.utils import dense_to_sparse

from graspe.fusion.agnn import AGNN, ConvHead, HeadMajorDenseGATConv, SharedNormDenseGCNConv
from graspe.fusion.graph import FeatureLayout, adjacency, candidate_adjacency, edge_reliability, laplacian

torch.set_num_threads(1)
LAYOUT = FeatureLayout()
N = LAYOUT.n


def _feature_sets() -> dict[str, tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
    g = torch.Generator().manual_seed(0)
    b = 6
    rand = torch.rand(b, N, generator=g, dtype=torch.float64)
    alt = (torch.arange(N) % 2).double().expand(b, N).clone()
    r_rand = torch.rand(b, generator=g, dtype=torch.float64)
    return {
        "random": (rand, r_rand, torch.rand(b, generator=g, dtype=torch.float64)),
        "constant": (torch.full((b, N), 0.3, dtype=torch.float64), r_rand, r_rand),
        "alternating-0-1": (alt, torch.zeros(b, dtype=torch.float64), torch.ones(b, dtype=torch.float64)),
        "extremes-unreliable": (
            torch.bernoulli(rand),
            torch.zeros(b, dtype=torch.float64),
            torch.zeros(b, dtype=torch.float64),
        ),
        "out-of-range-r": (
            rand,
            torch.full((b,), 1.7, dtype=torch.float64),
            torch.full((b,), -0.5, dtype=torch.float64),
        ),
    }


@pytest.mark.parametrize("case", list(_feature_sets()))
@pytest.mark.parametrize("lam", [15.0, 1e4])
def test_lemma1_w_is_symmetric_non_negative_zero_diagonal(case: str, lam: float) -> None:
    """W is symmetric, non-negative (at most 1), with a zero diagonal, for any features and lambda."""
    f, ri, rp = _feature_sets()[case]
    w = adjacency(f, ri, rp, lam)
    assert torch.equal(w, w.transpose(1, 2))
    assert (w >= 0).all() and (w <= 1).all()
    assert (torch.diagonal(w, dim1=1, dim2=2) == 0).all()
    assert torch.isfinite(w).all()


@pytest.mark.parametrize("case", list(_feature_sets()))
def test_lemma2_laplacian_is_psd_and_decomposes(case: str) -> None:
    """L = D - W is positive semi-definite and equals U Lambda U^T with orthonormal U."""
    f, ri, rp = _feature_sets()[case]
    lap = laplacian(adjacency(f, ri, rp, 15.0))
    evals, u = torch.linalg.eigh(lap)
    scale = lap.abs().amax().clamp(min=1.0)
    assert (evals >= -1e-10 * scale).all()
    torch.testing.assert_close(u @ torch.diag_embed(evals) @ u.transpose(1, 2), lap, atol=1e-9, rtol=0)
    torch.testing.assert_close(
        u.transpose(1, 2) @ u, torch.eye(N, dtype=torch.float64).expand_as(lap), atol=1e-9, rtol=0
    )
    x = torch.randn(lap.shape[0], N, 1, dtype=torch.float64)
    assert ((x.transpose(1, 2) @ lap @ x) >= -1e-9).all()


def test_r_ij_table_on_unordered_pairs() -> None:
    """r_ij is the mean for image-point pairs, r_img / r_point for pairs with one of them, 1 otherwise."""
    r = edge_reliability(torch.tensor([0.2]), torch.tensor([0.8]))[0]
    img, pt, other = 0, 45, 100
    assert r[img, pt] == r[pt, img] == pytest.approx(0.5)
    assert r[img, img + 1] == r[img, other] == r[other, img] == pytest.approx(0.2)
    assert r[pt, pt + 1] == r[pt, other] == r[other, pt] == pytest.approx(0.8)
    assert r[other, other + 1] == 1.0
    assert torch.equal(r, r.T)


def test_eq7_values_and_reliability_effect() -> None:
    """W_ij = exp(-lambda |df| (2 - r_ij)); lower image reliability weakens the image nodes' edges."""
    f = torch.rand(1, N, generator=torch.Generator().manual_seed(1))
    w_hi = adjacency(f, torch.tensor([1.0]), torch.tensor([1.0]), 15.0)
    w_lo = adjacency(f, torch.tensor([0.0]), torch.tensor([1.0]), 15.0)
    d = (f[0, 3] - f[0, 7]).abs()
    assert w_hi[0, 3, 7] == pytest.approx(math.exp(-15.0 * float(d)), rel=1e-5)
    assert w_lo[0, 3, 7] == pytest.approx(math.exp(-30.0 * float(d)), rel=1e-5)
    assert (w_lo[0, :40] <= w_hi[0, :40]).all()
    torch.testing.assert_close(w_lo[0, 80:, 80:], w_hi[0, 80:, 80:])
    torch.testing.assert_close(adjacency(f, None, None, 15.0), w_hi)


def _small_graph() -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(2)
    f = torch.rand(1, N, generator=g)
    w = adjacency(f, torch.tensor([0.7]), torch.tensor([0.4]), 15.0)[0, :7, :7]
    return torch.rand(7, 3, generator=g), w


def test_dense_gcn_equals_sparse_gcn() -> None:
    """DenseGCNConv on the dense W gives the same output as GCNConv on the same weighted edges."""
    x, w = _small_graph()
    dense, sparse = DenseGCNConv(3, 5), GCNConv(3, 5)
    sparse.lin.weight.data.copy_(dense.lin.weight.data)
    sparse.bias.data.copy_(torch.randn(5))
    dense.bias.data.copy_(sparse.bias.data)
    edge_index, edge_weight = dense_to_sparse(w)
    torch.testing.assert_close(
        dense(x[None], w[None])[0], sparse(x, edge_index, edge_weight), atol=1e-5, rtol=1e-5
    )


def test_dense_gat_equals_sparse_gat() -> None:
    """DenseGATConv on W's connectivity gives the same output as GATConv with self loops."""
    x, w = _small_graph()
    dense, sparse = DenseGATConv(3, 4, heads=2, concat=False), GATConv(3, 4, heads=2, concat=False)
    sparse.lin.weight.data.copy_(dense.lin.weight.data)
    sparse.att_src.data.copy_(dense.att_src.data.view_as(sparse.att_src))
    sparse.att_dst.data.copy_(dense.att_dst.data.view_as(sparse.att_dst))
    dense.bias.data.copy_(torch.randn(4))
    sparse.bias.data.copy_(dense.bias.data)
    edge_index, _ = dense_to_sparse(w)
    dense.eval(), sparse.eval()
    torch.testing.assert_close(dense(x[None], w[None])[0], sparse(x, edge_index), atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("heads, concat", [(1, False), (3, False), (2, True)])
def test_head_major_gat_equals_dense_gat(heads: int, concat: bool) -> None:
    """The head-major GAT layer gives DenseGATConv's output with the same parameters, with or without gaps."""
    torch.manual_seed(3)
    ref = DenseGATConv(5, 4, heads=heads, concat=concat)
    ours = HeadMajorDenseGATConv(5, 4, heads=heads, concat=concat)
    ours.load_state_dict(ref.state_dict())
    x = torch.randn(3, 9, 5)
    adj = torch.rand(3, 9, 9)
    adj = (adj + adj.transpose(1, 2)) / 2
    sparse_adj = adj * (torch.rand(3, 9, 9) > 0.5)
    for a in (adj, sparse_adj):
        torch.testing.assert_close(ours(x, a), ref(x, a), atol=1e-6, rtol=1e-5)
    assert repr(ours).startswith("HeadMajorDenseGATConv(5, 4")


def test_gat_residual_adds_a_skip_of_the_input() -> None:
    """With residual=True the GAT output is the attention output plus a linear map of each node's input."""
    torch.manual_seed(4)
    plain = HeadMajorDenseGATConv(5, 4, heads=2, concat=False)
    skip = HeadMajorDenseGATConv(5, 4, heads=2, concat=False, residual=True)
    assert skip.res is not None
    skip.load_state_dict({**plain.state_dict(), "res.weight": skip.res.weight.data})
    x, adj = torch.randn(2, 6, 5), torch.rand(2, 6, 6)
    torch.testing.assert_close(skip(x, adj), plain(x, adj) + skip.res(x))


def test_agnn_and_conv_head_shapes_and_ranges() -> None:
    """A-GNN and the no-agnn head map graphs to T probabilities in [0, 1]; bad shapes are refused."""
    torch.manual_seed(0)
    f = torch.rand(5, N)
    w = adjacency(f, torch.rand(5), torch.rand(5))
    for head, out in ((AGNN(N, 10), AGNN(N, 10)(f, w)), (ConvHead(N, 10), ConvHead(N, 10)(f))):
        assert out.shape == (5, 10) and ((out >= 0) & (out <= 1)).all()
        assert "nodes=120" in repr(head)
    with pytest.raises(ValueError, match=r"[Ee]xpected"):
        AGNN(N, 10)(f[:, :100], w)


def test_adjacency_refuses_wrong_node_count() -> None:
    """A feature vector whose length is not N raises ValueError naming the expected shape."""
    with pytest.raises(ValueError, match=r"\(B, 120\)"):
        adjacency(torch.rand(2, 119), torch.rand(2), torch.rand(2))


@pytest.mark.parametrize("reliable", [True, False])
def test_candidate_adjacency_is_bit_identical_to_adjacency(reliable: bool) -> None:
    """K candidates of one observation (rows equal outside f_traj): the shared-block W is Eq. 7's exactly."""
    g = torch.Generator().manual_seed(5)
    k, ts = 7, LAYOUT.traj_slice
    f = torch.rand(1, N, generator=g).expand(k, N).clone()
    f[:, ts] = torch.rand(k, LAYOUT.n_traj, generator=g)
    f[2, ts] = f[0, ts]  # two candidates with the same trajectory, and nodes equal across the slice
    f[3, ts.start] = f[3, 0]
    r_img, r_point = (0.27, 0.81) if reliable else (None, None)
    ref = adjacency(
        f,
        None if r_img is None else torch.full((k,), r_img),
        None if r_point is None else torch.full((k,), r_point),
        15.0,
        LAYOUT,
    )
    got = candidate_adjacency(f, r_img, r_point, 15.0, LAYOUT)
    assert torch.equal(got, ref)
    with pytest.raises(ValueError, match="both"):
        candidate_adjacency(f, 0.5, None)
    with pytest.raises(ValueError, match=r"\(K, 120\)"):
        candidate_adjacency(f[:, :100], 0.5, 0.5)


def test_shared_norm_gcn_equals_dense_gcn_and_agnn_its_layers() -> None:
    """W + I normalised once, then the layer: DenseGCNConv's output; A-GNN is the chain of the parents."""
    torch.manual_seed(6)
    ref, ours = DenseGCNConv(4, 5), SharedNormDenseGCNConv(4, 5)
    ours.load_state_dict(ref.state_dict())
    ours.bias.data.copy_(torch.randn(5))
    ref.bias.data.copy_(ours.bias.data)
    x, f = torch.randn(3, N, 4), torch.rand(3, N)
    w = adjacency(f, torch.rand(3), torch.rand(3))
    torch.testing.assert_close(ours.forward_normalised(x, SharedNormDenseGCNConv.normalise(w)), ref(x, w))
    torch.testing.assert_close(ours(x, w), ref(x, w))
    head = AGNN(N, 10).eval()
    h = torch.relu(DenseGCNConv.forward(head.gcn1, f.unsqueeze(-1), w))
    h = torch.relu(DenseGCNConv.forward(head.gcn2, head.gat(h, w), w))
    chain = torch.sigmoid(head.fc2(torch.relu(head.fc1(h.flatten(1)))))
    torch.testing.assert_close(head(f, w), chain)
