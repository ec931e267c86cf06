"""Algorithm 1 of the paper: recover a policy from an attacked state with BAM's attention map.

F = psi[1:l-1](s_A) are the first-conv activations, M = BAM's attention map of F. Readings of
``f_rec = f^(l-1) * f^BAM`` followed by ``psi[l:N](f_rec)``:

- ``mask`` (default): F_rec = F * M, then the network from the BAM layer on (BAM, conv2, conv3, fc).
- ``mask-skip``: F_rec = F * M fed straight to conv2, skipping BAM.
- ``literal``: F_rec = F * (F + F * M), F times BAM's output, then the network from the BAM layer on.
"""

from __future__ import annotations

import torch
from stable_baselines3.common.policies import ActorCriticPolicy

from barrel_lib.models import NatureCNN, policy_logits

VARIANTS = ("mask", "mask-skip", "literal")


def recovered_activations(extractor: NatureCNN, obs: torch.Tensor, variant: str = "mask") -> torch.Tensor:
    """F_rec for observations in [0, 1] under the chosen reading of Algorithm 1."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown recovery variant {variant!r}; valid: {', '.join(VARIANTS)}")
    if extractor.bam is None:
        raise ValueError("recovery needs a BAM-CNN; this feature extractor has no BAM layer")
    parts = extractor.intermediates(obs)
    if variant == "literal":
        return parts.F * parts.bam_out
    return parts.F * parts.M


def recover_features(extractor: NatureCNN, obs: torch.Tensor, variant: str = "mask") -> torch.Tensor:
    """The 512 features psi[l:N](F_rec) of the recovered activations."""
    f_rec = recovered_activations(extractor, obs, variant)
    return extractor.after_bam(f_rec) if variant == "mask-skip" else extractor.after_conv1(f_rec)


def recover(policy: ActorCriticPolicy, obs: torch.Tensor, variant: str = "mask") -> torch.Tensor:
    """Recovered action logits (the policy pi~(a|s_A)) for observations in [0, 1]."""
    return policy_logits(policy, recover_features(policy.features_extractor, obs, variant))
