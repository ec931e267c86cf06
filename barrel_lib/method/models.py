"""Nature-CNN and BAM-CNN feature extractors (the paper's two architectures) and the BAM module."""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from barrel_lib.core.precision import autocast, check_precision

ARCHITECTURES = ("nature", "bam")
# How BAM combines its two gates: the BAM paper (Park et al. 2018) writes M = sigmoid(Mc + Ms); BAM's public
# code computes sigmoid(Mc * Ms). Both give the output F + F * M and, with r = 4 and no batch-norm, the
# same 1,993 parameters, so the paper's count cannot tell which BARReL used.
BAM_FORMS = ("sum", "product")


class ChannelGate(nn.Module):
    """BAM channel attention: global average pool, then an MLP C -> C/r -> C giving a (N, C, 1, 1) map."""

    def __init__(self, channels: int, reduction: int = 4) -> None:
        super().__init__()
        self.mlp = nn.Sequential(
            nn.Linear(channels, channels // reduction),
            nn.ReLU(),
            nn.Linear(channels // reduction, channels),
        )

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        return self.mlp(f.mean(dim=(2, 3)))[:, :, None, None]


class SpatialGate(nn.Module):
    """BAM spatial attention: 1x1 reduce, two dilated 3x3 convs, 1x1 to one (N, 1, H, W) map."""

    def __init__(self, channels: int, reduction: int = 4, dilation: int = 4) -> None:
        super().__init__()
        hidden = channels // reduction
        self.net = nn.Sequential(
            nn.Conv2d(channels, hidden, kernel_size=1),
            nn.ReLU(),
            nn.Conv2d(hidden, hidden, kernel_size=3, padding=dilation, dilation=dilation),
            nn.ReLU(),
            nn.Conv2d(hidden, hidden, kernel_size=3, padding=dilation, dilation=dilation),
            nn.ReLU(),
            nn.Conv2d(hidden, 1, kernel_size=1),
        )

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        return self.net(f)


class BAM(nn.Module):
    """Bottleneck Attention Module (Park et al. 2018) without batch-norm: F -> F + F * M(F), with
    M = sigmoid(Mc(F) + Ms(F)) (``form="sum"``, the BAM paper) or sigmoid(Mc(F) * Ms(F)) (``"product"``,
    BAM's public code)."""

    def __init__(self, channels: int, reduction: int = 4, dilation: int = 4, form: str = "sum") -> None:
        super().__init__()
        if form not in BAM_FORMS:
            raise ValueError(f"unknown BAM form {form!r}; valid: {', '.join(BAM_FORMS)}")
        self.form = form
        self.channel = ChannelGate(channels, reduction)
        self.spatial = SpatialGate(channels, reduction, dilation)

    def attention(self, f: torch.Tensor) -> torch.Tensor:
        """The attention map M(F) in (0, 1), broadcast to the shape of F."""
        mc, ms = self.channel(f), self.spatial(f)
        return torch.sigmoid(mc + ms if self.form == "sum" else mc * ms)

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        return f + f * self.attention(f)


@dataclass
class Intermediates:
    """The named tensors of one forward pass: conv1 activations F, attention M (None without BAM), BAM output."""

    F: torch.Tensor
    M: torch.Tensor | None
    bam_out: torch.Tensor
    features: torch.Tensor


class NatureCNN(BaseFeaturesExtractor):
    """SB3's Nature CNN (8x8/4 -> 32, 4x4/2 -> 64, 3x3/1 -> 64, fc 512), optionally with BAM after conv1.

    Inputs are already scaled to [0, 1] by the SB3 policy (``normalize_images``). Observations are
    made channels-last (``channels_last``), which oneDNN's convolutions run faster on CPU (the same
    function: only the input's memory layout changes): the PPO update 1.25x (AMD EPYC) to 1.4x (Intel
    Xeon) in float32, 1.03-1.15x under bf16 on the Intel Xeon (``benchmarks.layout_speed``). In training the
    rollout buffer hands the update channels-last batches already (``training.ChannelsLastRolloutBuffer``).
    ``precision="bfloat16"`` runs ``forward`` under bf16 autocast and returns float32 features; training
    chooses it per machine (``barrel_lib.core.precision``), and every loaded checkpoint computes in float32.
    """

    channels_last = True  # the input layout; False (the stock NCHW) only to compare (benchmarks.layout_speed)

    def __init__(
        self,
        observation_space: gym.spaces.Box,
        features_dim: int = 512,
        bam: bool = False,
        precision: str = "float32",
        bam_form: str = "sum",
    ) -> None:
        super().__init__(observation_space, features_dim)
        self.precision = check_precision(precision, allow_auto=False)
        n_input_channels = observation_space.shape[0]
        self.conv1 = nn.Sequential(nn.Conv2d(n_input_channels, 32, kernel_size=8, stride=4), nn.ReLU())
        self.bam = BAM(32, form=bam_form) if bam else None
        self.rest = nn.Sequential(
            nn.Conv2d(32, 64, kernel_size=4, stride=2),
            nn.ReLU(),
            nn.Conv2d(64, 64, kernel_size=3, stride=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            n_flatten = self.rest(self.conv1(torch.zeros(1, *observation_space.shape))).shape[1]
        self.linear = nn.Sequential(nn.Linear(n_flatten, features_dim), nn.ReLU())

    def conv1_activations(self, x: torch.Tensor) -> torch.Tensor:
        """F = psi[1:l-1](x): the first convolution's (ReLU) activations, computed channels-last."""
        return self.conv1(x.contiguous(memory_format=torch.channels_last) if self.channels_last else x)

    def after_conv1(self, f: torch.Tensor) -> torch.Tensor:
        """psi[l:N]: the network from the BAM layer (identity for Nature-CNN) on, applied to conv1 activations."""
        return self.after_bam(self.bam(f) if self.bam is not None else f)

    def after_bam(self, h: torch.Tensor) -> torch.Tensor:
        """The network after the BAM layer: conv2, conv3, fc."""
        return self.linear(self.rest(h))

    def intermediates(self, x: torch.Tensor) -> Intermediates:
        """Forward pass that keeps F (conv1 activations), M (attention map) and the BAM output by name."""
        f = self.conv1_activations(x)
        m = self.bam.attention(f) if self.bam is not None else None
        bam_out = f + f * m if m is not None else f
        return Intermediates(F=f, M=m, bam_out=bam_out, features=self.after_bam(bam_out))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        with autocast(self.precision, observations.device):
            features = self.after_conv1(self.conv1_activations(observations))
        return features.float()


def check_arch(arch: str) -> str:
    """Return ``arch`` if it is one of the paper's architectures, else raise an error listing them."""
    if arch not in ARCHITECTURES:
        raise ValueError(f"unknown architecture {arch!r}; valid: {', '.join(ARCHITECTURES)}")
    return arch


def policy_kwargs(arch: str, precision: str = "float32", bam_form: str = "sum") -> dict:
    """SB3 ``policy_kwargs`` that put the named architecture into ``CnnPolicy``."""
    extractor = {"bam": check_arch(arch) == "bam", "precision": precision}
    if bam_form != "sum":  # recorded only where it differs, so older resume points and sidecars read as "sum"
        extractor["bam_form"] = bam_form
    return {
        "net_arch": [],  # SB3's CnnPolicy default for its NatureCNN: the heads sit directly on the 512 features
        "features_extractor_class": NatureCNN,
        "features_extractor_kwargs": extractor,
    }


def count_parameters(module: nn.Module) -> int:
    """Number of parameters of a module."""
    return sum(p.numel() for p in module.parameters())


def build_policy(arch: str, n_actions: int, bam_form: str = "sum") -> ActorCriticPolicy:
    """A fresh SB3 ``CnnPolicy``-equivalent actor-critic with the named feature extractor (float32)."""
    obs_space = gym.spaces.Box(0, 255, (4, 84, 84), dtype="uint8")
    return ActorCriticPolicy(obs_space, gym.spaces.Discrete(n_actions), lambda _: 0.0,
                             **policy_kwargs(arch, bam_form=bam_form))


def parameter_counts(arch: str, n_actions: int) -> dict[str, int]:
    """Our counts (feature extractor, whole SB3 actor-critic policy) beside the paper's reported total."""
    from barrel_lib.core.paper import parameter_totals  # data/paper holds the paper's numbers, once

    policy = build_policy(arch, n_actions)
    return {
        "features_extractor": count_parameters(policy.features_extractor),
        "policy": count_parameters(policy),
        "paper": parameter_totals()[arch],
    }


def policy_logits(policy: ActorCriticPolicy, features: torch.Tensor) -> torch.Tensor:
    """Action logits of an SB3 actor-critic policy from extracted features."""
    return policy.action_net(policy.mlp_extractor.forward_actor(features))


def obs_logits(policy: ActorCriticPolicy, obs: torch.Tensor) -> torch.Tensor:
    """Action logits for observations in [0, 1] (float, shape (N, 4, 84, 84))."""
    return policy_logits(policy, policy.features_extractor(obs))
