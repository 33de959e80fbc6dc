"""A small convolutional encoder of binary map images.

The GAN and CVAE baselines condition on it (as in the paper), and OCTNet with
``image_features`` reads a window's cells through it beside its S_H features.
"""
from __future__ import annotations

import torch
from torch import nn


class MapEncoder(nn.Module):
    """Convolutional encoder of binary map images.

    Binary map image ``(B, 1, H, W)`` -> ``(B, out_dim)``: three stride-2 convolutions
    (16, 32, 64 channels, LeakyReLU), pooled to 5x5, one linear layer.
    """

    def __init__(self, out_dim: int = 128):
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(1, 16, 4, 2, 1), nn.LeakyReLU(0.2),
            nn.Conv2d(16, 32, 4, 2, 1), nn.LeakyReLU(0.2),
            nn.Conv2d(32, 64, 4, 2, 1), nn.LeakyReLU(0.2),
            nn.AdaptiveAvgPool2d(5), nn.Flatten(), nn.Linear(64 * 25, out_dim))

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.net(images)
