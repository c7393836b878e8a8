"""Triangle meshes with UVs indexed apart from positions, as OBJ stores them.

A garment panel shares 3D positions with its neighbours along seams but has
UVs of its own, so positions and UVs keep separate index arrays
(``faces_f3`` into ``verts_v3``, ``face_uvs_f3`` into ``uvs_t2``). Each face
belongs to one group (an OBJ ``g``, a pattern panel).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class UVMesh:
    """A triangle mesh with optional UVs and per-face groups.

    Attributes:
        verts_v3: ``(V, 3)`` float64 positions in metres.
        faces_f3: ``(F, 3)`` int64 indices into ``verts_v3``.
        uvs_t2: ``(T, 2)`` float64 UVs (any unit; garment panels use cm), or ``None``.
        face_uvs_f3: ``(F, 3)`` int64 indices into ``uvs_t2``, or ``None``.
        face_groups_f: ``(F,)`` int64 group index of each face.
        group_names: one name per group.
        lines_e2: optional ``(E, 2)`` vertex pairs of OBJ ``l`` lines (GarmageSet stitches).
    """

    verts_v3: np.ndarray
    faces_f3: np.ndarray
    uvs_t2: np.ndarray | None = None
    face_uvs_f3: np.ndarray | None = None
    face_groups_f: np.ndarray = field(default=None)  # type: ignore[assignment]
    group_names: list[str] = field(default_factory=list)
    lines_e2: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.verts_v3 = np.asarray(self.verts_v3, dtype=np.float64)
        self.faces_f3 = np.asarray(self.faces_f3, dtype=np.int64).reshape(-1, 3)
        if self.face_groups_f is None:
            self.face_groups_f = np.zeros(len(self.faces_f3), dtype=np.int64)
        self.face_groups_f = np.asarray(self.face_groups_f, dtype=np.int64)
        if not self.group_names:
            n = int(self.face_groups_f.max()) + 1 if len(self.face_groups_f) else 1
            self.group_names = [f"group_{g}" for g in range(n)]
        if self.uvs_t2 is not None:
            self.uvs_t2 = np.asarray(self.uvs_t2, dtype=np.float64)
            if self.face_uvs_f3 is None:
                self.face_uvs_f3 = self.faces_f3.copy()
            self.face_uvs_f3 = np.asarray(self.face_uvs_f3, dtype=np.int64).reshape(-1, 3)

    @property
    def has_uvs(self) -> bool:
        """Whether every face has UVs."""
        return self.uvs_t2 is not None and self.face_uvs_f3 is not None

    @property
    def triangles_f33(self) -> np.ndarray:
        """``(F, 3, 3)`` corner positions of each face."""
        return self.verts_v3[self.faces_f3]

    @property
    def face_areas_f(self) -> np.ndarray:
        """``(F,)`` 3D triangle areas in square metres."""
        t = self.triangles_f33
        return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)

    def validate(self, name: str = "mesh") -> None:
        """Raise ``ValueError`` naming ``name`` if the mesh cannot be converted.

        Checks: at least one face, finite positions and UVs, indices in range,
        one group per face.
        """
        v, f = self.verts_v3, self.faces_f3
        if v.ndim != 2 or v.shape[1] != 3:
            raise ValueError(f"{name}: vertices must have shape (V, 3), got {v.shape}")
        if len(f) == 0 or len(v) == 0:
            raise ValueError(f"{name}: the mesh is empty (no faces); nothing to convert")
        if not np.isfinite(v).all():
            bad = int(np.flatnonzero(~np.isfinite(v).all(axis=1))[0])
            raise ValueError(f"{name}: vertex {bad} has a NaN or infinite coordinate")
        if f.min() < 0 or f.max() >= len(v):
            raise ValueError(f"{name}: a face index is outside 0..{len(v) - 1}")
        if len(self.face_groups_f) != len(f):
            raise ValueError(f"{name}: {len(self.face_groups_f)} group ids for {len(f)} faces")
        if self.face_groups_f.min() < 0 or self.face_groups_f.max() >= len(self.group_names):
            raise ValueError(f"{name}: a face group id has no group name")
        if self.has_uvs:
            uv, fu = self.uvs_t2, self.face_uvs_f3
            if fu.shape != f.shape:
                raise ValueError(f"{name}: {len(fu)} UV faces for {len(f)} faces")
            if len(uv) == 0 or fu.min() < 0 or fu.max() >= len(uv):
                raise ValueError(f"{name}: a UV index is outside the UV list")
            if not np.isfinite(uv).all():
                raise ValueError(f"{name}: a UV coordinate is NaN or infinite")
