"""Arranging panels around the body before a drape: arrangement points computed from the body (:mod:`.points`),
placing and wrapping a panel at one (:mod:`.place`), and arranging a whole pattern from its seams, names and shapes
(:mod:`.auto`)."""
