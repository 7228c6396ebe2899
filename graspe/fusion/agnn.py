"""The attention graph neural network A-GNN (Section IV-E) and the ``no-agnn`` ablation head.

A-GNN over the reliability-aware feature graph (node features: the scalar f_vec(i))::

    h1 = ReLU(GCN(f_vec, W))            16 channels, Kipf & Welling: D^-1/2 (W + I) D^-1/2 h Theta
    h2 = Dropout(GAT(h1, W))            multi-head graph attention, heads averaged to 16 channels
    h3 = ReLU(GCN(h2, W))               16 channels
    E_hat = sigmoid(L2(ReLU(L1(flatten(h3)))))    two dense layers, T outputs

on dense, batched adjacency (torch_geometric's DenseGCNConv and DenseGATConv, the latter with its
attention laid out head-major for speed; on 120-node complete graphs the dense layers are much
faster than the sparse ones and give the same result). The graph
attention uses W only as connectivity (every pair is connected, W_ij > 0), the convolutions use
its weights.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch_geometric.nn import DenseGATConv, DenseGCNConv
from torch_geometric.nn.dense.linear import Linear

__all__ = ["AGNN", "ConvHead", "HeadMajorDenseGATConv", "SharedNormDenseGCNConv"]


class SharedNormDenseGCNConv(DenseGCNConv):
    r"""torch_geometric's :class:`~torch_geometric.nn.dense.DenseGCNConv`, its normalised adjacency reusable.

    The parent normalises ``A + I`` to ``D^-1/2 (A + I) D^-1/2`` on every call; the A-GNN's two
    convolutions work on the same W, so :meth:`normalise` does it once and
    :meth:`forward_normalised` applies the layer to it. ``forward`` is the parent's, and the two
    steps give its result (a test checks it).
    """

    @staticmethod
    def normalise(adj: Tensor, loop_value: float = 1.0) -> Tensor:
        """``D^-1/2 (A + loop I) D^-1/2`` of ``adj`` ``(B, N, N)``, as the parent computes it."""
        adj = adj.clone()
        idx = torch.arange(adj.shape[-1], dtype=torch.long, device=adj.device)
        adj[:, idx, idx] = loop_value
        deg_inv_sqrt = adj.sum(dim=-1).clamp(min=1).pow(-0.5)
        return deg_inv_sqrt.unsqueeze(-1) * adj * deg_inv_sqrt.unsqueeze(-2)

    def forward_normalised(self, x: Tensor, adj_norm: Tensor) -> Tensor:
        """The layer on an adjacency already normalised by :meth:`normalise` (with this layer's loop)."""
        out = torch.matmul(adj_norm, self.lin(x))
        return out + self.bias if self.bias is not None else out


class HeadMajorDenseGATConv(DenseGATConv):
    r"""torch_geometric's :class:`~torch_geometric.nn.dense.DenseGATConv`, attention laid out head-major.

    Same parameters, initialisation and output as the parent (a test checks it against both the
    parent and the sparse ``GATConv``); the attention logits are built as ``(B, H, N, N)`` so the
    softmax over the source nodes runs over contiguous memory, which on a CPU is several times
    faster than the parent's ``(B, N, N, H)`` layout.

    .. math::
        \alpha_{ij} = \mathrm{softmax}_j \mathrm{LeakyReLU}(a_s^\top \Theta x_j + a_d^\top \Theta x_i)
        \ \text{over}\ j : A_{ij} \ne 0, \qquad x'_i = \sum_j \alpha_{ij} \Theta x_j + b

    With ``residual=True`` a learnable linear skip ``W_r x_i`` is added to the output, as
    ``GATConv(residual=True)`` does: on a complete graph the attention alone averages nearly the
    same neighbours for every node, and the skip keeps each node's own feature.

    Args:
        in_channels, out_channels, heads, concat, negative_slope, dropout, bias: As DenseGATConv.
        residual: Add the linear skip connection (default ``False``: exactly DenseGATConv).

    Shapes:
        - x: ``(B, N, F)``; adj: ``(B, N, N)``; mask: ``(B, N)`` or ``None``
        - output: ``(B, N, H C)`` (concat) or ``(B, N, C)``
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        heads: int = 1,
        concat: bool = True,
        negative_slope: float = 0.2,
        dropout: float = 0.0,
        bias: bool = True,
        residual: bool = False,
    ) -> None:
        super().__init__(in_channels, out_channels, heads, concat, negative_slope, dropout, bias)
        self.residual = residual
        self.res: Linear | None = None
        if residual:
            self.res = Linear(
                in_channels,
                heads * out_channels if concat else out_channels,
                bias=False,
                weight_initializer="glorot",
            )
            self.res.reset_parameters()

    def reset_parameters(self) -> None:
        """Glorot attention and linear weights, zero bias (and the skip, if any)."""
        super().reset_parameters()
        if getattr(self, "res", None) is not None:
            self.res.reset_parameters()  # type: ignore[union-attr]

    def forward(self, x: Tensor, adj: Tensor, mask: Tensor | None = None, add_loop: bool = True) -> Tensor:
        """Attention-weighted aggregation over the neighbours given by ``adj``."""
        x = x.unsqueeze(0) if x.dim() == 2 else x
        adj = adj.unsqueeze(0) if adj.dim() == 2 else adj
        heads, c = self.heads, self.out_channels
        b, n, _ = x.size()
        # Missing edges (zeros of adj, the diagonal excepted with add_loop), counted without copying
        # adj: on the feature graph every pair is connected and the mask below is skipped.
        absent = adj.numel() - int(torch.count_nonzero(adj))
        if add_loop:
            diag = adj.diagonal(dim1=-2, dim2=-1)
            absent -= diag.numel() - int(torch.count_nonzero(diag))
        h = self.lin(x).view(b, n, heads, c)
        a_src = (h * self.att_src).sum(dim=-1).transpose(1, 2)  # (B, H, N)
        a_dst = (h * self.att_dst).sum(dim=-1).transpose(1, 2)
        alpha = F.leaky_relu(
            a_dst.unsqueeze(-1) + a_src.unsqueeze(-2), self.negative_slope
        )  # (B, H, dst, src)
        if absent:
            missing = adj == 0
            if add_loop:
                idx = torch.arange(n, dtype=torch.long, device=adj.device)
                missing[:, idx, idx] = False
            alpha = alpha.masked_fill(missing.unsqueeze(1), float("-inf"))
        alpha = alpha.softmax(dim=-1)
        alpha = F.dropout(alpha, p=self.dropout, training=self.training)
        out = (alpha @ h.transpose(1, 2)).transpose(1, 2)  # (B, N, H, C)
        out = out.reshape(b, n, heads * c) if self.concat else out.mean(dim=2)
        if self.res is not None:
            out = out + self.res(x)
        if self.bias is not None:
            out = out + self.bias
        if mask is not None:
            out = out * mask.view(-1, n, 1).to(x.dtype)
        return out


class AGNN(nn.Module):
    """GCN - GAT - dropout - GCN - dense - dense - sigmoid over a batch of feature graphs.

    Args:
        nodes: N, nodes per graph (120).
        horizon: T, outputs (10).
        channels: Channels of the graph layers (16).
        heads: Attention heads of the GAT layer (averaged).
        hidden: Width of the first dense layer.
        dropout: Dropout probability after the GAT layer.
        gat_residual: Give the GAT layer a linear skip connection (see
            :class:`HeadMajorDenseGATConv`; the paper does not say).

    Shapes:
        - x: ``(B, N)`` node values f_vec
        - adj: ``(B, N, N)`` weighted adjacency W (Eq. 7)
        - output: ``(B, T)`` E_hat in [0, 1]
    """

    def __init__(
        self,
        nodes: int = 120,
        horizon: int = 10,
        channels: int = 16,
        heads: int = 2,
        hidden: int = 64,
        dropout: float = 0.2,
        gat_residual: bool = True,
    ) -> None:
        super().__init__()
        self.nodes, self.horizon, self.channels = nodes, horizon, channels
        self.heads, self.hidden = heads, hidden
        self.gat_residual = gat_residual
        self.gcn1 = SharedNormDenseGCNConv(1, channels)
        self.gat = HeadMajorDenseGATConv(channels, channels, heads=heads, concat=False, residual=gat_residual)
        self.dropout = nn.Dropout(dropout)
        self.gcn2 = SharedNormDenseGCNConv(channels, channels)
        self.fc1 = nn.Linear(nodes * channels, hidden)
        self.fc2 = nn.Linear(hidden, horizon)

    def reset_parameters(self) -> None:
        """Reset every layer (glorot graph layers, default dense layers)."""
        for m in (self.gcn1, self.gat, self.gcn2, self.fc1, self.fc2):
            m.reset_parameters()

    def forward(self, x: Tensor, adj: Tensor) -> Tensor:
        """E_hat of each graph."""
        if x.dim() != 2 or adj.shape != (x.shape[0], self.nodes, self.nodes) or x.shape[1] != self.nodes:
            raise ValueError(
                f"AGNN: expected x (B, {self.nodes}) and adj (B, {self.nodes}, {self.nodes}) "
                f"(got {tuple(x.shape)} and {tuple(adj.shape)})"
            )
        norm = SharedNormDenseGCNConv.normalise(adj)  # W + I, normalised once for both convolutions
        h = torch.relu(self.gcn1.forward_normalised(x.unsqueeze(-1), norm))
        h = self.dropout(self.gat(h, adj))
        h = torch.relu(self.gcn2.forward_normalised(h, norm))
        return torch.sigmoid(self.fc2(torch.relu(self.fc1(h.flatten(1)))))

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(nodes={self.nodes}, horizon={self.horizon}, channels={self.channels}, "
            f"heads={self.heads}, hidden={self.hidden}, gat_residual={self.gat_residual})"
        )


class ConvHead(nn.Module):
    """The ``no-agnn`` ablation: three 1-D convolutions over f_vec instead of the graph layers.

    Same depth, channels and dense layers as :class:`AGNN`; no adjacency, hence no reliability.

    Args:
        nodes: N (120).
        horizon: T (10).
        channels: Channels of the convolutions (16).
        hidden: Width of the first dense layer.
        dropout: Dropout probability after the second convolution.

    Shapes:
        - x: ``(B, N)`` f_vec
        - output: ``(B, T)`` E_hat in [0, 1]
    """

    def __init__(
        self, nodes: int = 120, horizon: int = 10, channels: int = 16, hidden: int = 64, dropout: float = 0.2
    ) -> None:
        super().__init__()
        self.nodes, self.horizon, self.channels, self.hidden = nodes, horizon, channels, hidden
        self.conv1 = nn.Conv1d(1, channels, 3, padding=1)
        self.conv2 = nn.Conv1d(channels, channels, 3, padding=1)
        self.dropout = nn.Dropout(dropout)
        self.conv3 = nn.Conv1d(channels, channels, 3, padding=1)
        self.fc1 = nn.Linear(nodes * channels, hidden)
        self.fc2 = nn.Linear(hidden, horizon)

    def reset_parameters(self) -> None:
        """Reset every layer to PyTorch's defaults."""
        for m in (self.conv1, self.conv2, self.conv3, self.fc1, self.fc2):
            m.reset_parameters()

    def forward(self, x: Tensor) -> Tensor:
        """E_hat of each feature vector."""
        if x.dim() != 2 or x.shape[1] != self.nodes:
            raise ValueError(f"ConvHead: expected x (B, {self.nodes}) (got {tuple(x.shape)})")
        h = torch.relu(self.conv1(x.unsqueeze(1)))
        h = self.dropout(torch.relu(self.conv2(h)))
        h = torch.relu(self.conv3(h))
        return torch.sigmoid(self.fc2(torch.relu(self.fc1(h.flatten(1)))))

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(nodes={self.nodes}, horizon={self.horizon}, channels={self.channels}, "
            f"hidden={self.hidden})"
        )
