"""Algorithm 1 of the paper: recover a policy from an attacked state with BAM's attention map.

F = psi[1:l-1](s_A) are the first-conv activations, M = BAM's attention map of F. Algorithm 1 writes
``f^BAM = psi[1:l](s_A)``, ``f_rec = f^(l-1) * f^BAM`` and ``pi~ = psi[l:N](f_rec)``, which admits two
choices, each two ways: f^BAM is the attention map M (what the text's "applying element-wise
multiplication [of the maps] allows us to prune" describes) or BAM's output F + F * M (what psi[1:l]
literally computes); and psi[l:N] starts at the BAM layer (index l, so BAM runs again on f_rec) or after
it. The four readings:

- ``mask`` (default): F_rec = F * M, then the network from the BAM layer on (BAM, conv2, conv3, fc).
- ``mask-skip``: F_rec = F * M fed straight to conv2, skipping BAM.
- ``literal``: F_rec = F * (F + F * M), F times BAM's output, then the network from the BAM layer on.
- ``literal-skip``: F_rec = F * (F + F * M) fed straight to conv2.
"""

from __future__ import annotations

import torch
from stable_baselines3.common.policies import ActorCriticPolicy

from barrel_lib.method.models import NatureCNN, policy_logits

VARIANTS = ("mask", "mask-skip", "literal", "literal-skip")


def recovered_activations(extractor: NatureCNN, obs: torch.Tensor, variant: str = "mask") -> torch.Tensor:
    """F_rec for observations in [0, 1] under the chosen reading of Algorithm 1."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown recovery variant {variant!r}; valid: {', '.join(VARIANTS)}")
    if extractor.bam is None:
        raise ValueError("recovery needs a BAM-CNN; this feature extractor has no BAM layer")
    f = extractor.conv1_activations(obs)  # F; not ``intermediates``, which also runs the rest of the network
    m = extractor.bam.attention(f)
    if variant.startswith("literal"):
        return f * (f + f * m)  # F times BAM's output
    return f * m


def recover_features(extractor: NatureCNN, obs: torch.Tensor, variant: str = "mask") -> torch.Tensor:
    """The 512 features psi[l:N](F_rec) of the recovered activations."""
    f_rec = recovered_activations(extractor, obs, variant)
    return extractor.after_bam(f_rec) if variant.endswith("-skip") else extractor.after_conv1(f_rec)


def recover(policy: ActorCriticPolicy, obs: torch.Tensor, variant: str = "mask") -> torch.Tensor:
    """Recovered action logits (the policy pi~(a|s_A)) for observations in [0, 1]."""
    return policy_logits(policy, recover_features(policy.features_extractor, obs, variant))
