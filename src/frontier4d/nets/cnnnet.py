"""The baseline's CNN (Li et al. 2019, HouseExpo; paper Sec. V-B "baseline"): local crop -> Q(command).

Input: the ``uint8 [S, S]`` belief crop of :class:`frontier4d.env.local.LocalExploreEnv` (codes FREE /
OCCUPIED / UNKNOWN), one-hot encoded into 3 channels (so the network never reads the codes as an
intensity scale). Architecture: the Nature-DQN convolution stack (Mnih et al. 2015: 8x8 stride 4, 4x4
stride 2, 3x3 stride 1, ReLU) with ``channels`` (default 16-32-32, half of Nature-DQN's widths for a
64 x 64 single-frame input on a CPU), one hidden fully connected layer and one Q-value per command
(forward, rotate left, rotate right). No frame stacking: the crop is a map, it already integrates history.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import torch
from torch import nn

from frontier4d.config import check_field_types, check_fields, number_tuple
from frontier4d.errors import ConfigError
from frontier4d.grid import UNKNOWN

N_CODES = UNKNOWN + 1


@dataclass(frozen=True)
class CNNConfig:
    """Architecture of :class:`LocalCNN` (saved with its weights)."""

    crop_px: int = 64
    """Side of the input crop in pixels (LocalEnvConfig: 4 m x 16 px/m)."""
    channels: tuple[int, ...] = (16, 32, 32)
    """Output channels of the three convolutions (kernels 8/4/3, strides 4/2/1)."""
    hidden: int = 256
    """Width of the fully connected layer."""
    n_actions: int = 3
    """Forward, rotate left, rotate right."""

    def validate(self) -> CNNConfig:
        check_field_types(self)
        if len(self.channels) != 3 or min(self.channels) < 1:
            raise ConfigError(f"CNNConfig.channels must be three positive widths, got {self.channels}")
        if self.crop_px < 36:
            raise ConfigError(
                f"CNNConfig.crop_px must be >= 36 (the convolution stack's receptive field), "
                f"got {self.crop_px}"
            )
        if self.hidden < 1 or self.n_actions < 1:
            raise ConfigError("CNNConfig.hidden and n_actions must be >= 1")
        return self

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["channels"] = list(self.channels)
        return d

    @classmethod
    def from_dict(cls, data: dict) -> CNNConfig:
        check_fields(cls, data)
        kw = dict(data)
        if "channels" in kw:
            kw["channels"] = number_tuple(f"{cls.__name__}.channels", kw["channels"])
        return cls(**kw).validate()


def one_hot_codes(crops: torch.Tensor) -> torch.Tensor:
    """``uint8/long [B, S, S]`` belief codes -> ``float32 [B, 3, S, S]`` one-hot planes."""
    return nn.functional.one_hot(crops.long().clamp_(0, N_CODES - 1), N_CODES).permute(0, 3, 1, 2).float()


class LocalCNN(nn.Module):
    """Q(crop, command). Shapes: crops ``[B, S, S]`` (uint8 codes) -> q ``[B, n_actions]``."""

    def __init__(self, config: CNNConfig | None = None) -> None:
        super().__init__()
        self.config = (config or CNNConfig()).validate()
        c1, c2, c3 = self.config.channels
        self.features = nn.Sequential(
            nn.Conv2d(N_CODES, c1, 8, stride=4),
            nn.ReLU(),
            nn.Conv2d(c1, c2, 4, stride=2),
            nn.ReLU(),
            nn.Conv2d(c2, c3, 3, stride=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        s = self.config.crop_px
        side = ((s - 8) // 4 + 1 - 4) // 2 + 1 - 2
        self.head = nn.Sequential(
            nn.Linear(c3 * side * side, self.config.hidden),
            nn.ReLU(),
            nn.Linear(self.config.hidden, self.config.n_actions),
        )

    def forward(self, crops: torch.Tensor) -> torch.Tensor:
        if crops.dim() != 3 or crops.shape[1:] != (self.config.crop_px, self.config.crop_px):
            raise ConfigError(
                f"LocalCNN expects crops [B, {self.config.crop_px}, {self.config.crop_px}], "
                f"got {tuple(crops.shape)}"
            )
        return self.head(self.features(one_hot_codes(crops)))
