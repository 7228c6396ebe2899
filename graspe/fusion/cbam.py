r"""CBAM: convolutional block attention module (Woo et al., ECCV 2018), used inside ImgNet.

Channel attention then spatial attention, each a multiplicative gate:

.. math::
    M_c(F) = \sigma(\mathrm{MLP}(\mathrm{AvgPool}(F)) + \mathrm{MLP}(\mathrm{MaxPool}(F))), \quad
    M_s(F) = \sigma(f^{7 \times 7}([\mathrm{AvgPool}_c(F); \mathrm{MaxPool}_c(F)])),

    F' = M_c(F) \odot F, \quad F'' = M_s(F') \odot F'.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ["CBAM"]


class CBAM(nn.Module):
    """Channel and spatial attention over a feature map.

    Args:
        channels: Channels C of the feature map.
        reduction: Reduction ratio r of the channel MLP (hidden ``max(C // r, 4)``; 16 in CBAM).
        kernel_size: Kernel of the spatial attention convolution (7).

    Shapes:
        - input: ``(B, C, H, W)``
        - output: ``(B, C, H, W)``
    """

    def __init__(self, channels: int, reduction: int = 16, kernel_size: int = 7) -> None:
        super().__init__()
        self.channels, self.reduction, self.kernel_size = channels, reduction, kernel_size
        hidden = max(channels // reduction, 4)
        self.mlp = nn.Sequential(
            nn.Conv2d(channels, hidden, 1, bias=False),
            nn.ReLU(inplace=True),
            nn.Conv2d(hidden, channels, 1, bias=False),
        )
        self.spatial = nn.Conv2d(2, 1, kernel_size, padding=kernel_size // 2, bias=False)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Kaiming initialisation of the convolutions."""
        for m in (*self.mlp, self.spatial):
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")

    def forward(self, x: Tensor) -> Tensor:
        """Gate ``x`` by channel, then by spatial attention."""
        b, c = x.shape[:2]
        # The shared MLP (1x1 convolutions on 1x1 maps) as linear maps with the same weights, on the
        # average- and max-pooled vectors at once: the same values, a quarter of the operations.
        down: Tensor = self.mlp[0].weight  # type: ignore[assignment]
        up: Tensor = self.mlp[2].weight  # type: ignore[assignment]
        pooled = torch.cat([x.mean(dim=(2, 3)), x.amax(dim=(2, 3))])  # (2B, C)
        att = F.linear(torch.relu(F.linear(pooled, down.view(down.shape[0], c))), up.view(c, -1))
        x = x * torch.sigmoid(att[:b] + att[b:]).view(b, c, 1, 1)
        s = torch.cat([x.mean(dim=1, keepdim=True), x.amax(dim=1, keepdim=True)], dim=1)
        return x * torch.sigmoid(self.spatial(s))

    def __repr__(self) -> str:
        name = type(self).__name__
        return f"{name}({self.channels}, reduction={self.reduction}, kernel_size={self.kernel_size})"
