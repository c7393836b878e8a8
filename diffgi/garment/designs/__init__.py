"""The compositional design space: garment components (hoods, :mod:`.hoods`) combined into garments."""
