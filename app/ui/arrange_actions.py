"""The window's arrangement actions (a mixin of :class:`~app.ui.main_window.StudioWindow`): the Place dock, arrange
all, seam suggestions, the arrangement shown in 3D, and the plausibility check of each full drape."""

from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QDialog, QDockWidget, QLabel

from app.model import arrange_edits
from app.ui.arrange import PlacementPanel, SeamSuggestionDialog
from diffgi.garment.templates import Body


class ArrangeActions:
    """Mixed into the window; :meth:`_arrange_setup` builds the dock (call it once the window's widgets exist).
    The window declares the signals ``arrangement_shown`` (the arrangement's cloth mesh now in the 3D view) and
    ``plausibility_checked`` (the report of the last full drape)."""

    def _arrange_setup(self) -> None:
        self.placement = PlacementPanel()
        dock = QDockWidget("Place", self)
        dock.setObjectName("Place")
        dock.setWidget(self.placement)
        self.addDockWidget(Qt.DockWidgetArea.LeftDockWidgetArea, dock)
        self.place_dock = dock
        self._arranged_at: dict[str, str] = {}
        self._points_body = None
        self._show_arrangement = False
        self._viewport_body = Body()  # the measurements of the mannequin in the 3D view
        self.plausibility_label = QLabel("")
        self.statusBar().addWidget(self.plausibility_label)
        dock.visibilityChanged.connect(lambda shown: shown and self._fill_points())
        p = self.placement
        p.place_requested.connect(self.place_panel)
        p.arrange_requested.connect(self.arrange_all)
        p.suggest_requested.connect(self.suggest_seams_dialog)
        p.arrangement_toggled.connect(self.set_show_arrangement)
        p.picking_toggled.connect(self.set_point_picking)
        self.canvas.selection_changed.connect(self._placement_selection)
        self.project_applied.connect(self._after_apply)
        self.drape_done.connect(self._after_drape)
        self.drapes.checked.connect(self._show_plausibility)

    def _fill_points(self) -> None:
        body = arrange_edits.project_body(self.project)
        if body != self._points_body:
            self.placement.set_points(arrange_edits.point_labels(self.project))
            self._points_body = body

    def _placement_selection(self, name: str) -> None:
        panel = self.project.pattern.panel(name) if name and name in self.project.pattern.panel_names else None
        wrap = panel.wrap if panel is not None else None
        placed = panel is not None and (any(panel.translation) or any(panel.rotation) or wrap is not None)
        self.placement.show_panel(name or None, self._arranged_at.get(name), bool(wrap and wrap.radius < 0),
                                  wrap is not None or not placed)  # an unplaced panel: wrap it, by default

    def set_point_picking(self, on: bool) -> None:
        """While on, a left click on the mannequin chooses the arrangement point nearest it."""
        self.viewport.set_body_picking(self.pick_point_at if on else None)

    def pick_point_at(self, xyz_m) -> str:
        """Choose the arrangement point nearest ``xyz_m`` (a point on the mannequin, metres); returns its name."""
        self._fill_points()
        name = arrange_edits.nearest_point(self.project, xyz_m)
        self.placement.choose(name)
        self.statusBar().showMessage(f"Arrangement point: {self.placement.points.currentText()}", 4000)
        return name

    def place_panel(self, name: str, point: str, inside: bool = False, wrap: bool = True) -> None:
        """Place panel ``name`` at arrangement ``point`` (one undoable edit)."""
        self._edit(lambda: arrange_edits.place_panel(self.project, name, point, inside, wrap), f"Place {name}")
        self._arranged_at[name] = point

    def arrange_all(self) -> None:
        """Arrange every panel from scratch (one undoable edit)."""
        project, points = arrange_edits.arrange_all(self.project)
        self._arranged_at.update(points)
        self.commit(project, "Arrange all panels")
        self.statusBar().showMessage(f"Arranged {len(points)} panels on the body", 5000)

    def suggest_seams_dialog(self, accept: bool | None = None) -> list:
        """Offer seams for the unsewn edges; the ticked ones are sewn (one undoable edit). ``accept`` answers the
        dialog without showing it (tests): ``True`` sews the ticked ones, ``False`` none. Returns the seams sewn."""
        dialog = SeamSuggestionDialog(arrange_edits.seam_suggestions(self.project), self)
        # the ticked suggestions are drawn dashed on the canvas while the dialog is open
        dialog.list.itemChanged.connect(lambda _item: self.canvas.show_suggestions(dialog.chosen()))
        self.canvas.show_suggestions(dialog.chosen())
        try:
            if accept is None:
                ok = dialog.exec() == QDialog.DialogCode.Accepted
            else:
                ok = accept
            chosen = dialog.chosen() if ok else []
        finally:
            self.canvas.clear_suggestions()
            dialog.deleteLater()
        if chosen:
            self._edit(lambda: arrange_edits.add_seams(self.project, chosen), f"Sew {len(chosen)} suggested seams")
        return chosen

    def set_show_arrangement(self, on: bool) -> None:
        """Show the panels where they start (placed and wrapped round the body) instead of the drape."""
        self._show_arrangement = on
        if on:
            self._draw_arrangement()
        elif self.last_result is not None:
            self.viewport.show_garment(self.last_result.mesh, self.last_result.mesh.group_names)

    def _after_apply(self) -> None:
        body = self.project.body_measurements
        if body != self._viewport_body:  # the mannequin the garment is made for
            from diffgi.garment.body import mannequin

            self.viewport.set_body(mannequin(body))
            self._viewport_body = body
            if self.place_dock.isVisible():
                self._fill_points()
        if self._show_arrangement:
            self._draw_arrangement()

    def _draw_arrangement(self) -> None:
        from diffgi.garment.drape import DrapeSettings, cloth_mesh
        from diffgi.mesh import UVMesh

        pattern, _ = self.project.pattern.without_problems()
        if not pattern.panels:
            self.viewport.clear_garment()
            return
        cm = cloth_mesh(pattern, DrapeSettings(max_area_cm2=30.0, spacing_cm=5.0))
        mesh = UVMesh(cm.xyz_v3, cm.faces_f3, cm.uv_v2, cm.faces_f3.copy(), cm.panel_v[cm.faces_f3[:, 0]],
                      pattern.panel_names)
        self.viewport.show_garment(mesh, pattern.panel_names)
        self.arrangement_shown.emit(mesh)

    def _after_drape(self, result) -> None:
        if self._show_arrangement:  # the arrangement stays in view over the new drape
            self._draw_arrangement()

    def _show_plausibility(self, request, report) -> None:
        """Report an implausible drape in the status bar and offer physics. The drape engine checks each full drape
        where it was made, after it is shown (``report``; ``None`` for a garment without pattern UVs, which is
        not measured)."""
        if report is None:
            return
        if report.plausible:
            self.plausibility_label.setText("")
        else:
            self.plausibility_label.setText(f"\u26a0 implausible drape: {report.problems[0]} - try Refine with "
                                            "physics (Ctrl+P)")
        self.plausibility_checked.emit(report)
