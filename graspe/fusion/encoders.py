"""Feature encoders of Section IV-B: ImgNet, PointNet, VelNet and TrajNet.

Each maps one modality to a short feature vector in [0, 1] (a sigmoid at the end), the nodes of
the feature graph: f_img (40), f_point (40), f_traj (20), f_vel (20). Inputs arrive as the
preprocessing produces them (:mod:`graspe.fusion.preprocess`): uint8 images, points in metres,
velocities in m/s and rad/s; each encoder normalises its own input.

The logits before each sigmoid pass through a batch norm (not in the paper). Without it the
features of a freshly initialised encoder all sit near 0.5 (about 0.4-0.6), the graph of Eq. 7
is nearly complete and uniform, and the head learns very slowly; with it the features spread
over (0, 1) from the first step.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import TypeVar

import torch
from torch import Tensor, nn
from torch.nn.utils.fusion import fuse_conv_bn_eval, fuse_linear_bn_eval
from torchvision.models.resnet import BasicBlock

from graspe.fusion.cbam import CBAM

__all__ = ["ImgNet", "MaxPool2x2", "PointNet", "TrajNet", "VelNet", "fold_batch_norms"]

_IMAGENET_MEAN = (0.485, 0.456, 0.406)
_IMAGENET_STD = (0.229, 0.224, 0.225)


def _init_weights(module: nn.Module) -> None:
    for m in module.modules():
        if isinstance(m, nn.Conv2d | nn.Conv1d):
            nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.BatchNorm2d | nn.BatchNorm1d):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)
        elif isinstance(m, nn.Linear):
            m.reset_parameters()
        elif isinstance(m, CBAM):
            m.reset_parameters()


_M = TypeVar("_M", bound=nn.Module)
_CONV = (nn.Conv1d, nn.Conv2d)
_NORM = (nn.BatchNorm1d, nn.BatchNorm2d)


def fold_batch_norms(module: _M) -> _M:
    """An eval-mode copy of ``module`` with every batch norm folded into the layer before it.

    In eval mode a batch norm is an affine map per channel, so it can be merged into the weights
    and bias of the convolution or linear layer that feeds it (torch's ``fuse_conv_bn_eval`` and
    ``fuse_linear_bn_eval``); the norm becomes an identity. Folded here: consecutive (convolution,
    norm) and (linear, norm) pairs in a ``Sequential`` (ImgNet's stem and shortcuts, PointNet's
    MLP), the two pairs of each ResNet ``BasicBlock``, and each encoder's ``fc`` / ``out_norm``.
    The copy computes the same function up to rounding, with a fifth fewer operations in ImgNet;
    ``module`` itself is left as it is (its state dict keeps its layout).
    """
    m = copy.deepcopy(module).eval()
    for sub in list(m.modules()):
        if isinstance(sub, nn.Sequential):
            for i in range(len(sub) - 1):
                a, b = sub[i], sub[i + 1]
                if isinstance(a, _CONV) and isinstance(b, _NORM):
                    sub[i], sub[i + 1] = fuse_conv_bn_eval(a, b), nn.Identity()
                elif isinstance(a, nn.Linear) and isinstance(b, nn.BatchNorm1d):
                    sub[i], sub[i + 1] = fuse_linear_bn_eval(a, b), nn.Identity()
        if isinstance(sub, BasicBlock):
            sub.conv1, sub.bn1 = fuse_conv_bn_eval(sub.conv1, sub.bn1), nn.Identity()
            sub.conv2, sub.bn2 = fuse_conv_bn_eval(sub.conv2, sub.bn2), nn.Identity()
        fc, norm = getattr(sub, "fc", None), getattr(sub, "out_norm", None)
        if isinstance(fc, nn.Linear) and isinstance(norm, nn.BatchNorm1d):
            sub.fc, sub.out_norm = fuse_linear_bn_eval(fc, norm), nn.Identity()
    return m


class ImgNet(nn.Module):
    """ResNet18 with CBAM between its stages; f_img = sigmoid(fc(pool(features))) (Section IV-B1).

    The stages are torchvision's :class:`~torchvision.models.resnet.BasicBlock`, two per stage
    with ``width, 2 width, 4 width, 8 width`` channels; ``width = 64`` is ResNet18 exactly (the
    ``paper`` profile), a smaller width the same network thinner. Weights start random (no
    download).

    Args:
        width: Channels of the first stage (64 for ResNet18).
        out_features: Length of f_img (40).
        cbam: Whether to put a CBAM after each stage.

    Shapes:
        - input: ``(B, 3, H, W)`` uint8 RGB (or float in [0, 1])
        - output: ``(B, out_features)`` in [0, 1]
    """

    mean: Tensor
    std: Tensor

    def __init__(self, width: int = 64, out_features: int = 40, cbam: bool = True) -> None:
        super().__init__()
        self.width, self.out_features, self.use_cbam = width, out_features, cbam
        self.register_buffer("mean", torch.tensor(_IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(_IMAGENET_STD).view(1, 3, 1, 1), persistent=False)
        self.stem = nn.Sequential(
            nn.Conv2d(3, width, 7, stride=2, padding=3, bias=False),
            nn.BatchNorm2d(width),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(3, stride=2, padding=1),
        )
        stages: list[nn.Module] = []
        channels = width
        for i, planes in enumerate((width, 2 * width, 4 * width, 8 * width)):
            stride = 1 if i == 0 else 2
            down = None
            if stride != 1 or channels != planes:
                down = nn.Sequential(
                    nn.Conv2d(channels, planes, 1, stride=stride, bias=False), nn.BatchNorm2d(planes)
                )
            blocks: list[nn.Module] = [BasicBlock(channels, planes, stride, down), BasicBlock(planes, planes)]
            if cbam:
                blocks.append(CBAM(planes))
            stages.append(nn.Sequential(*blocks))
            channels = planes
        self.stages = nn.Sequential(*stages)
        self.fc = nn.Linear(channels, out_features)
        self.out_norm = nn.BatchNorm1d(out_features)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Kaiming convolutions, unit batch norms, default linear layers."""
        _init_weights(self)

    def forward(self, image: Tensor) -> Tensor:
        """f_img of a batch of images."""
        x = image.to(self.mean.dtype) / 255.0 if image.dtype == torch.uint8 else image  # float32, or bfloat16
        x = (x - self.mean) / self.std
        x = self.stages(self.stem(x))
        return torch.sigmoid(self.out_norm(self.fc(x.mean(dim=(2, 3)))))

    def __repr__(self) -> str:
        return f"{type(self).__name__}(width={self.width}, out={self.out_features}, cbam={self.use_cbam})"


class PointNet(nn.Module):
    """PointNet: a shared per-point MLP, max pooling, a linear layer and a sigmoid (Section IV-B2).

    The points are those of the front half-plane (x > 0 in the footprint frame), N_p of them,
    scaled by ``1 / scale_m``.

    Args:
        widths: Channels of the shared MLP layers (1x1 convolutions with batch norm and ReLU).
        out_features: Length of f_point (40).
        scale_m: Range scale of the input coordinates [m] (10).

    Shapes:
        - input: ``(B, N_p, 3)`` float points [m]
        - output: ``(B, out_features)`` in [0, 1]
    """

    def __init__(
        self, widths: Sequence[int] = (64, 128, 256), out_features: int = 40, scale_m: float = 10.0
    ) -> None:
        super().__init__()
        self.widths, self.out_features, self.scale_m = tuple(widths), out_features, float(scale_m)
        layers: list[nn.Module] = []
        c = 3
        for w in self.widths:
            layers += [nn.Conv1d(c, w, 1, bias=False), nn.BatchNorm1d(w), nn.ReLU(inplace=True)]
            c = w
        self.mlp = nn.Sequential(*layers)
        self.fc = nn.Linear(c, out_features)
        self.out_norm = nn.BatchNorm1d(out_features)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Kaiming convolutions, unit batch norms, default linear layer."""
        _init_weights(self)

    def forward(self, points: Tensor) -> Tensor:
        """f_point of a batch of point sets."""
        x = self.mlp(points.transpose(1, 2) / self.scale_m)
        return torch.sigmoid(self.out_norm(self.fc(x.amax(dim=2))))

    def __repr__(self) -> str:
        return f"{type(self).__name__}(widths={self.widths}, out={self.out_features}, scale_m={self.scale_m})"


class VelNet(nn.Module):
    """Four dilated 1-D convolutions over the velocity history V_t (Section IV-B3).

    ``V_t`` is 50 steps of ``(v, w)`` (100 values), read as two channels over 50 steps; kernel 3,
    dilations ``(3, 2, 2, 2)``, ReLU after each, then a linear layer and a sigmoid.

    Args:
        channels: Channels of each convolution.
        steps: Length of V_t (50).
        out_features: Length of f_vel (20).
        dilations: Dilation of each convolution.

    Shapes:
        - input: ``(B, steps, 2)`` float (v [m/s], w [rad/s])
        - output: ``(B, out_features)`` in [0, 1]
    """

    def __init__(
        self,
        channels: int = 16,
        steps: int = 50,
        out_features: int = 20,
        dilations: Sequence[int] = (3, 2, 2, 2),
    ) -> None:
        super().__init__()
        self.channels, self.steps, self.out_features = channels, steps, out_features
        self.dilations = tuple(dilations)
        layers: list[nn.Module] = []
        c, length = 2, steps
        for d in self.dilations:
            layers += [nn.Conv1d(c, channels, 3, dilation=d), nn.ReLU(inplace=True)]
            c, length = channels, length - 2 * d
        if length < 1:
            raise ValueError(f"VelNet: {steps} steps are too few for dilations {self.dilations}")
        self.convs = nn.Sequential(*layers)
        self.fc = nn.Linear(channels * length, out_features)
        self.out_norm = nn.BatchNorm1d(out_features)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Kaiming convolutions, default linear layer."""
        _init_weights(self)

    def forward(self, velocity: Tensor) -> Tensor:
        """f_vel of a batch of velocity histories."""
        return torch.sigmoid(self.out_norm(self.fc(self.convs(velocity.transpose(1, 2)).flatten(1))))

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(channels={self.channels}, steps={self.steps}, out={self.out_features}, "
            f"dilations={self.dilations})"
        )


class MaxPool2x2(nn.Module):
    """2x2 max pooling with stride 2, the forward of ``nn.MaxPool2d(2)`` (odd last row/column dropped).

    The maximum of the four strided sub-grids; on a CPU several times faster than
    ``nn.MaxPool2d`` for the few-channel maps of TrajNet, and it pools uint8 images too. (At exact
    ties the gradient is shared between the tied inputs rather than given to one of them.)

    Shapes:
        - input: ``(B, C, H, W)``
        - output: ``(B, C, H // 2, W // 2)``
    """

    def forward(self, x: Tensor) -> Tensor:
        """Max over each 2x2 window."""
        h, w = x.shape[-2] - x.shape[-2] % 2, x.shape[-1] - x.shape[-1] % 2
        x = x[..., :h, :w]
        top = torch.maximum(x[..., 0::2, 0::2], x[..., 0::2, 1::2])
        return torch.maximum(top, torch.maximum(x[..., 1::2, 0::2], x[..., 1::2, 1::2]))


class TrajNet(nn.Module):
    """Three poolings and three convolutions over the trajectory image I_t^traj (Section IV-B4).

    In the order the paper names them: each stage a 2x2 max pooling, then a convolution (kernels
    ``(3, 2, 2)``) and ReLU; then flatten, a linear layer to the feature length and a sigmoid.
    Pooling first costs a quarter of convolving the full-size binary image and loses little of a
    filled band.

    Args:
        height, width: Size of the trajectory image [px].
        channels: Channels of the three convolutions.
        out_features: Length of f_traj (20).
        extra_features: Length of a vector per candidate that the linear layer takes beside the
            flattened maps (0, the paper's TrajNet; the geometric prior of :mod:`graspe.fusion.prior`).

    Shapes:
        - input: ``(S, 1, height, width)`` uint8 or float binary image, and with ``extra_features``
          an ``(S, extra_features)`` float vector
        - output: ``(S, out_features)`` in [0, 1]
    """

    def __init__(
        self, height: int, width: int, channels: Sequence[int] = (8, 16, 16), out_features: int = 20,
        extra_features: int = 0,
    ) -> None:
        super().__init__()
        self.height, self.width, self.out_features = height, width, out_features
        if extra_features < 0:
            raise ValueError(f"TrajNet: extra_features must be >= 0 (got {extra_features})")
        self.extra_features = int(extra_features)
        self.channels = tuple(channels)
        if len(self.channels) != 3:
            raise ValueError(f"TrajNet: expected 3 channel counts (got {self.channels})")
        layers: list[nn.Module] = []
        c = 1
        for k, out in zip((3, 2, 2), self.channels, strict=True):
            layers += [
                MaxPool2x2(),
                nn.Conv2d(c, out, k, padding=1 if k == 3 else 0),
                nn.ReLU(inplace=True),
            ]
            c = out
        self.convs = nn.Sequential(*layers)
        with torch.no_grad():
            n = self.convs(torch.zeros(1, 1, height, width)).numel()
        self.fc = nn.Linear(n + self.extra_features, out_features)
        self.out_norm = nn.BatchNorm1d(out_features)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Kaiming convolutions, default linear layer."""
        _init_weights(self)

    def forward(self, trajectory: Tensor, extra: Tensor | None = None) -> Tensor:
        """f_traj of a batch of trajectory images (and their extra vectors, when the net takes them)."""
        x = self.convs[0](trajectory)  # pool the binary uint8 image before converting it
        x = self.convs[1:](x.to(self.fc.weight.dtype) if x.dtype == torch.uint8 else x).flatten(1)
        if self.extra_features:
            if extra is None or extra.shape != (x.shape[0], self.extra_features):
                got = None if extra is None else tuple(extra.shape)
                raise ValueError(
                    f"TrajNet: expected an extra input of shape ({x.shape[0]}, {self.extra_features}) "
                    f"(the geometric prior), got {got}"
                )
            x = torch.cat([x, extra.to(x.dtype)], dim=1)
        return torch.sigmoid(self.out_norm(self.fc(x)))

    def __repr__(self) -> str:
        extra = f", extra={self.extra_features}" if self.extra_features else ""
        return (
            f"{type(self).__name__}({self.height}x{self.width}, channels={self.channels}, "
            f"out={self.out_features}{extra})"
        )
