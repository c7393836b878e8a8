"""A window that shows a geometry image (position | TSDF | charts).

This is the first window of DiffGI Studio; the pattern canvas and the 3D
viewport replace it as the app grows.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QImage, QPixmap
from PySide6.QtWidgets import QFileDialog, QLabel, QMainWindow, QMessageBox

from diffgi.convert import mesh_to_gi
from diffgi.geometry_image import GeometryImage
from diffgi.obj_io import load_mesh
from diffgi.preview import preview_image


def load_any(path: Path) -> GeometryImage:
    """A geometry image from an EXR, or converted from a mesh file."""
    if path.suffix.lower() == ".exr":
        return GeometryImage.load(path)
    return mesh_to_gi(load_mesh(path), source=path.name)


class GIWindow(QMainWindow):
    """Main window showing the preview of one geometry image."""

    loaded = Signal(str)

    def __init__(self) -> None:
        super().__init__()
        self.setWindowTitle("DiffGI Studio")
        self.gi: GeometryImage | None = None
        self._full: QPixmap | None = None
        self.image_label = QLabel("Open a mesh (OBJ) or a geometry image (EXR) with Ctrl+O")
        self.image_label.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.image_label.setMinimumSize(320, 120)
        self.setCentralWidget(self.image_label)
        menu = self.menuBar().addMenu("&File")
        menu.addAction("&Open...", "Ctrl+O", self._open_dialog)
        menu.addAction("&Quit", "Ctrl+Q", self.close)
        self.resize(1320, 520)

    def _fit(self) -> None:
        """Show the preview scaled (pixel-exact, keeping its aspect) to the window."""
        if self._full is not None:
            size = self.image_label.size()
            self.image_label.setPixmap(
                self._full.scaled(size, Qt.AspectRatioMode.KeepAspectRatio, Qt.TransformationMode.FastTransformation)
            )

    def resizeEvent(self, event) -> None:  # noqa: N802 (Qt naming)
        super().resizeEvent(event)
        self._fit()

    def _open_dialog(self) -> None:
        name, _ = QFileDialog.getOpenFileName(self, "Open", "", "Meshes and geometry images (*.obj *.ply *.glb *.exr)")
        if name:
            self.open_path(Path(name))

    def open_path(self, path: Path) -> bool:
        """Load ``path`` and show it; an error dialog (and no change) on failure."""
        try:
            gi = load_any(path)
        except (ValueError, FileNotFoundError, OSError) as exc:
            QMessageBox.critical(self, "Cannot open", str(exc))
            return False
        self.show_gi(gi, path.name)
        return True

    def show_gi(self, gi: GeometryImage, title: str) -> None:
        """Display a geometry image's preview."""
        self.gi = gi
        rgb = np.ascontiguousarray(preview_image(gi, tile=384))
        h, w, _ = rgb.shape
        image = QImage(rgb.data, w, h, 3 * w, QImage.Format.Format_RGB888).copy()
        self._full = QPixmap.fromImage(image)
        self._fit()
        m = gi.meta
        self.setWindowTitle(f"DiffGI Studio - {title}")
        self.statusBar().showMessage(
            f"{len(m.charts)} charts ({', '.join(m.chart_names)}), fill {m.fill_ratio:.1%}, "
            f"{gi.resolution}x{gi.resolution}, TSDF {m.tsdf_method}"
        )
        self.loaded.emit(title)
