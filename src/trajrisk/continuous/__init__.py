"""Continuous-time risk: collision at any time, not only at the sampling instants."""

from .refine import Refined, refine, refined_distribution, require_intra_step

__all__ = ["Refined", "refine", "refined_distribution", "require_intra_step"]
