"""The reliability-aware feature graph G_t (Section IV-D, Eq. 7, 8; Lemmas 1, 2).

The nodes are the N = 120 elements of ``f_vec = [f_img (40), f_point (40), f_traj (20), f_vel (20)]``
(DESIGN item 6: this order, as Section IV-D writes it). The weighted adjacency is Eq. 7::

    W_ij = exp(-lambda |f_vec(i) - f_vec(j)| (2 - r_ij))   (i != j),   W_ii = 0,

with the exponent ``(2 - r_ij)`` of Eq. 7 (DESIGN item 5; Lemma 1's proof prints ``r_ij``): an
unreliable modality (small r) gets steeper decays, hence weaker edges.

Eq. 8 as printed is not symmetric in i and j, yet Lemma 1 needs ``r_ij = r_ji``. We define r_ij on
the unordered pair of node types (DESIGN item 4):

================  =============================
pair              r_ij
================  =============================
image - point     (r_img + r_point) / 2
image - image     r_img
image - other     r_img
point - point     r_point
point - other     r_point
other - other     1
================  =============================

where "other" are the trajectory and velocity nodes (odometry is taken as reliable). The
``no-reliability`` ablation uses r_ij = 1 everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

__all__ = ["FeatureLayout", "adjacency", "candidate_adjacency", "edge_reliability", "laplacian"]


@dataclass(frozen=True)
class FeatureLayout:
    """Lengths of the feature vectors that make up f_vec, in order.

    Attributes:
        n_img: Length of f_img (40).
        n_point: Length of f_point (40).
        n_traj: Length of f_traj (20).
        n_vel: Length of f_vel (20).
    """

    n_img: int = 40
    n_point: int = 40
    n_traj: int = 20
    n_vel: int = 20

    @property
    def traj_slice(self) -> slice:
        """Where f_traj lies in f_vec (the nodes that differ between the candidates of one observation)."""
        start = self.n_img + self.n_point
        return slice(start, start + self.n_traj)

    @property
    def n(self) -> int:
        """N, the number of nodes (120)."""
        return self.n_img + self.n_point + self.n_traj + self.n_vel

    def node_types(self) -> Tensor:
        """``(N,)`` long: 0 image, 1 point, 2 other (trajectory, velocity) for each node."""
        return torch.cat(
            [
                torch.zeros(self.n_img, dtype=torch.long),
                torch.ones(self.n_point, dtype=torch.long),
                torch.full((self.n_traj + self.n_vel,), 2, dtype=torch.long),
            ]
        )

    def pair_coefficients(self) -> tuple[Tensor, Tensor, Tensor]:
        """``(a, b, c)``, each ``(N, N)``, with ``r_ij = a r_img + b r_point + c`` (Eq. 8, symmetric)."""
        t = self.node_types()
        ti, tj = t[:, None], t[None, :]
        img_any, pt_any = (ti == 0) | (tj == 0), (ti == 1) | (tj == 1)
        img_pt = img_any & pt_any
        a = (img_any & ~img_pt).float() + 0.5 * img_pt.float()
        b = (pt_any & ~img_pt).float() + 0.5 * img_pt.float()
        c = (~img_any & ~pt_any).float()
        return a, b, c


_COEFF_CACHE: dict[tuple[FeatureLayout, torch.device, torch.dtype], tuple[Tensor, Tensor, Tensor]] = {}


def _coefficients(
    layout: FeatureLayout, device: torch.device, dtype: torch.dtype
) -> tuple[Tensor, Tensor, Tensor]:
    key = (layout, device, dtype)
    if key not in _COEFF_CACHE:
        _COEFF_CACHE[key] = tuple(m.to(device=device, dtype=dtype) for m in layout.pair_coefficients())  # type: ignore[assignment]
    return _COEFF_CACHE[key]


def edge_reliability(r_img: Tensor, r_point: Tensor, layout: FeatureLayout | None = None) -> Tensor:
    """r_ij of Eq. 8 on unordered node pairs.

    Args:
        r_img: ``(B,)`` image reliabilities in [0, 1].
        r_point: ``(B,)`` point cloud reliabilities in [0, 1].
        layout: Node layout of f_vec.

    Returns:
        ``(B, N, N)`` symmetric r_ij.
    """
    layout = layout or FeatureLayout()
    a, b, c = _coefficients(layout, r_img.device, r_img.dtype)
    ri = r_img.clamp(0.0, 1.0).view(-1, 1, 1)
    rp = r_point.to(r_img.dtype).clamp(0.0, 1.0).view(-1, 1, 1)
    return a * ri + b * rp + c


def adjacency(
    f_vec: Tensor,
    r_img: Tensor | None = None,
    r_point: Tensor | None = None,
    lambda_: float = 15.0,
    layout: FeatureLayout | None = None,
) -> Tensor:
    """The weighted adjacency W of the reliability-aware feature graph (Eq. 7).

    Args:
        f_vec: ``(B, N)`` feature vectors in [0, 1].
        r_img, r_point: ``(B,)`` reliabilities; ``None`` for both gives r_ij = 1 (the
            ``no-reliability`` ablation).
        lambda_: lambda > 0, the edge weight scale (15).
        layout: Node layout of f_vec.

    Returns:
        ``(B, N, N)`` W: symmetric, entries in (0, 1] off the diagonal (or 0 on underflow), zero
        diagonal (Lemma 1).

    Raises:
        ValueError: If f_vec's node count does not match the layout, or lambda <= 0.
    """
    layout = layout or FeatureLayout()
    if f_vec.dim() != 2 or f_vec.shape[1] != layout.n:
        raise ValueError(f"adjacency: expected f_vec of shape (B, {layout.n}) (got {tuple(f_vec.shape)})")
    if not lambda_ > 0:
        raise ValueError(f"adjacency: expected lambda > 0 (got {lambda_})")
    dist = (f_vec.unsqueeze(2) - f_vec.unsqueeze(1)).abs()
    if r_img is None and r_point is None:
        scale = torch.ones((), dtype=f_vec.dtype, device=f_vec.device)
    else:
        if r_img is None or r_point is None:
            raise ValueError("adjacency: give both r_img and r_point, or neither")
        scale = 2.0 - edge_reliability(r_img.to(f_vec.dtype), r_point.to(f_vec.dtype), layout)
    w = torch.exp(-lambda_ * dist * scale)
    return w * (1.0 - torch.eye(layout.n, dtype=f_vec.dtype, device=f_vec.device))


def candidate_adjacency(
    f_vec: Tensor,
    r_img: float | None = None,
    r_point: float | None = None,
    lambda_: float = 15.0,
    layout: FeatureLayout | None = None,
) -> Tensor:
    """W (Eq. 7) of the K candidates of one observation, the same values as :func:`adjacency`.

    The rows of ``f_vec`` share every node but the trajectory nodes (f_img, f_point and f_vel
    are the observation's), and r_img, r_point are the observation's. So W is the same for all K
    outside the trajectory rows and columns: that block is computed once, and per candidate only
    the ``n_traj x N`` strip (about a fifth of the exponentials of :func:`adjacency`). Each entry
    is the same expression as in :func:`adjacency` (``|f_i - f_j|`` is exactly symmetric), so the
    result is bit-identical to it.

    Args:
        f_vec: ``(K, N)`` feature vectors of one observation's candidates (rows equal outside
            ``layout.traj_slice``; only the first row's shared nodes are read).
        r_img, r_point: The observation's reliabilities; ``None`` for both gives r_ij = 1.
        lambda_: lambda > 0 (15).
        layout: Node layout of f_vec.

    Returns:
        ``(K, N, N)`` W.
    """
    layout = layout or FeatureLayout()
    if f_vec.dim() != 2 or f_vec.shape[1] != layout.n or f_vec.shape[0] < 1:
        raise ValueError(
            f"candidate_adjacency: expected f_vec of shape (K, {layout.n}), K >= 1 (got {tuple(f_vec.shape)})"
        )
    k, n = f_vec.shape
    if (r_img is None) != (r_point is None):
        raise ValueError("candidate_adjacency: give both r_img and r_point, or neither")
    rel = (
        None
        if r_img is None or r_point is None
        else (torch.full((1,), r_img, dtype=f_vec.dtype), torch.full((1,), r_point, dtype=f_vec.dtype))
    )
    r1_img, r1_point = rel if rel is not None else (None, None)
    shared = adjacency(f_vec[:1], r1_img, r1_point, lambda_, layout)  # (1, N, N)
    w = shared.expand(k, n, n).clone()
    ts = layout.traj_slice
    dist = (f_vec[:, ts].unsqueeze(2) - f_vec.unsqueeze(1)).abs()  # (K, n_traj, N)
    if rel is None:
        strip = torch.exp(-lambda_ * dist * torch.ones((), dtype=f_vec.dtype, device=f_vec.device))
    else:
        scale = 2.0 - edge_reliability(rel[0], rel[1], layout)[:, ts]  # (1, n_traj, N)
        strip = torch.exp(-lambda_ * dist * scale)
    idx = torch.arange(layout.n_traj, device=f_vec.device)
    strip[:, idx, idx + ts.start] = 0.0
    w[:, ts, :] = strip
    w[:, :, ts] = strip.transpose(1, 2)
    return w


def laplacian(w: Tensor) -> Tensor:
    """Graph Laplacian ``L = D - W`` with ``D_ii = sum_j W_ij`` (Lemma 2); ``(..., N, N)``."""
    return torch.diag_embed(w.sum(dim=-1)) - w
