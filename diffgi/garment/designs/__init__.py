"""The compositional design space: bodices, sleeves, hoods, skirts, trousers and bands (:mod:`.tops`,
:mod:`.hoods`, :mod:`.skirts`, :mod:`.bottoms`), combined into families (:mod:`.families`), sampled around a body
with their free edges perturbed (:mod:`.perturb`). Patterns carry no placements: the auto-arrangement
(:mod:`diffgi.garment.arrange`) places them."""

from diffgi.garment.designs.families import FAMILIES, Sample, make, sample

__all__ = ["FAMILIES", "Sample", "make", "sample"]
