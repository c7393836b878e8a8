"""The DiffGI Studio window: the pattern canvas and the 3D viewport side by side, docks, menus, live drape.

Every edit goes through :meth:`StudioWindow.commit`, which pushes a
:class:`~app.ui.commands.ProjectCommand`; applying a project (on redo or
undo) redraws the canvas and docks and schedules a drape: at once when nothing is draping, else (a drag, edits
during a drape) once the edits pause for ``DRAPE_DEBOUNCE_MS``. Drapes
run on the :class:`~app.ui.drape_worker.DrapeService` thread; the result comes
back by signal and only this (GUI) thread touches the 3D view.

Drapes are progressive (``preview``, on by default): a quick one-sample preview is shown as soon as it
arrives (``preview_shown``; the latency label says "preview"), then the full-quality drape replaces it
(``drape_done``). :attr:`StudioWindow.last_result` is always a full drape; export and physics
refinement use :meth:`StudioWindow.full_drape`, which waits for the full drape while a preview is shown.
"""

from __future__ import annotations

import gc
from collections.abc import Callable, Hashable
from dataclasses import replace
from pathlib import Path

from PySide6.QtCore import Qt, QTimer, Signal
from PySide6.QtGui import QAction, QActionGroup, QCloseEvent, QKeySequence, QUndoStack
from PySide6.QtWidgets import (
    QDockWidget,
    QLabel,
    QMainWindow,
    QSplitter,
    QWidget,
)

from app.model import edits, files
from app.model.project import Project
from app.ui.arrange_actions import ArrangeActions
from app.ui.commands import ProjectCommand
from app.ui.docks import PanelList, PanelProperties, SeamList, grain_line
from app.ui.drape_actions import DRAPE_DEBOUNCE_MS, DrapeActions
from app.ui.file_actions import FileActions, empty_project

AUTOSAVE_MS = 30_000


class StudioWindow(FileActions, ArrangeActions, DrapeActions, QMainWindow):
    """The main window; ``pipeline_factory`` builds the drape pipeline (default: shipped weights).

    With ``isolate`` (the default) the drape runs in a process of its own and ``pipeline_factory``
    must be picklable (a module-level function or :func:`functools.partial`); ``isolate=False``
    drapes on a worker thread of this process (:class:`~app.ui.drape_worker.DrapeService`).
    ``native_view=False`` keeps the 3D view in the main window's surface instead of a native child window of
    its own (slower edits; for platforms where native child windows misbehave). ``preview=False`` turns the
    quick one-sample preview before each full drape off (see the module's docstring).

    Attributes:
        last_result: the last full-quality drape shown (:class:`~diffgi.pipeline.GarmentResult`), never a
            preview; ``None`` before the first.
        preview_result: the preview now shown in the 3D view, ``None`` while the view shows a full drape.
    """

    drape_done = Signal(object)  # the full-quality GarmentResult now shown
    preview_shown = Signal(object)  # a quick preview GarmentResult now shown (its full drape follows)
    drape_failed = Signal(str)
    project_applied = Signal()
    arrangement_shown = Signal(object)  # the arrangement's cloth mesh now in the 3D view (ArrangeActions)
    plausibility_checked = Signal(object)  # the Plausibility report of the last full drape (ArrangeActions)

    def __init__(self, pipeline_factory: Callable | None = None, autosave_ms: int = AUTOSAVE_MS,
                 parent: QWidget | None = None, isolate: bool = True, native_view: bool = True,
                 preview: bool = True) -> None:
        super().__init__(parent)
        from app.ui.canvas import PatternCanvas
        from app.ui.drape_worker import DrapeService
        from app.ui.viewport import GarmentViewport

        self.project = empty_project()
        self.path: Path | None = None
        self.last_result = None
        self.preview_result = None
        self.errors: list[str] = []  # every error shown in a dialog (tests read it)
        self.display_log: list[tuple[float, float]] = []  # perf_counter spans of showing each drape
        self.undo = QUndoStack(self)
        self.undo.cleanChanged.connect(self._title)
        self.canvas = PatternCanvas()
        self.viewport = GarmentViewport()
        split = QSplitter(Qt.Orientation.Horizontal)
        split.addWidget(self.canvas)
        split.addWidget(self.viewport)
        split.setSizes([700, 600])
        self.setCentralWidget(split)
        if native_view:
            # The 3D view in a native child window of its own. pyvistaqt's interactor is a QOpenGLWidget, and Qt
            # composes a window that holds one through OpenGL (software Mesa on many machines): every repaint of
            # the canvas, the docks and the status bar went through it, more than half of what an edit costs this
            # thread. In a native child the view is composed alone and the rest of the window is flushed as plain
            # pixels: an edit costs 7.5 ms instead of 20-22 (docs/results.md). Set once the viewport is in the window:
            # set while it was parentless, Qt painted the view once before its framebuffer existed.
            self.viewport.setAttribute(Qt.WidgetAttribute.WA_DontCreateNativeAncestors)
            self.viewport.setAttribute(Qt.WidgetAttribute.WA_NativeWindow)
        self.panels, self.properties, self.seams = PanelList(), PanelProperties(), SeamList()
        docks = {}
        for title, widget in (("Panels", self.panels), ("Seams", self.seams), ("Properties", self.properties)):
            dock = QDockWidget(title, self)
            dock.setObjectName(title)
            dock.setWidget(widget)
            self.addDockWidget(Qt.DockWidgetArea.LeftDockWidgetArea, dock)
            docks[title] = dock
        self.tabifyDockWidget(docks["Panels"], docks["Seams"])  # the canvas and the 3D view get the width
        docks["Panels"].raise_()
        self.latency = QLabel("no drape yet")
        self.statusBar().addPermanentWidget(self.latency)
        self.drapes = DrapeService(pipeline_factory, parent=self, isolate=isolate, preview=preview)
        self.drapes.previewed.connect(self._on_preview)
        self.drapes.finished.connect(self._on_drape)
        self.drapes.failed.connect(self._on_drape_failed)
        self.drapes.pipeline_ready.connect(lambda text: self.statusBar().showMessage(f"Drape model: {text}", 5000))
        # an edit drapes at once when nothing is draping (the leading edge); edits that follow within the debounce
        # (a drag) wait for a pause of DRAPE_DEBOUNCE_MS, then drape the last of them (the trailing edge)
        self._drape_timer = QTimer(self, singleShot=True, interval=DRAPE_DEBOUNCE_MS, timeout=self._trailing_drape)
        self.auto_drape = True  # False: edits schedule no drape (tests about files)
        self._undraped = False  # the pattern changed since the last drape request
        self._autosave_timer = QTimer(self, interval=autosave_ms, timeout=self.autosave)
        self._autosave_timer.start()
        self._dirty_since_autosave = False
        self._sleeve_dialog = None
        self._stop_full_wait: Callable[[], None] | None = None  # ends full_drape's wait while it runs
        self._sleeve_session = 0
        self._shown = False
        self._connect()
        self._arrange_setup()
        self.tabifyDockWidget(docks["Properties"], self.place_dock)
        docks["Properties"].raise_()
        self._menus()
        self._title()
        self.resize(1500, 860)
        # everything loaded so far (torch, VTK, Qt wrappers) lives as long as the app: keep it out of the
        # collector's scans, whose full passes over it otherwise pause the event loop for tens of milliseconds
        gc.collect()
        gc.freeze()

    # -- wiring ------------------------------------------------------------------------------------------------
    def _connect(self) -> None:
        self.canvas.edited.connect(self.commit)
        self.canvas.selection_changed.connect(self._select)
        self.canvas.status.connect(lambda text: self.statusBar().showMessage(text, 4000))
        self.panels.selected.connect(lambda name: name and self.canvas.select_panel(name))
        p = self.properties
        p.renamed.connect(lambda old, new: self._edit(lambda: edits.rename_panel(self.project, old, new),
                                                      f"Rename {old} to {new}"))
        p.grain_changed.connect(lambda name, deg: self._edit(
            lambda: edits.set_panel_properties(self.project, name, grain_line=grain_line(
                self.project.pattern.panel(name), deg)), f"Grain line of {name}", ("grain", name)))
        p.label_changed.connect(lambda name, text: self._edit(
            lambda: edits.set_panel_properties(self.project, name, label=text), f"Label of {name}"))
        p.symmetric_changed.connect(lambda name, on: self._edit(
            lambda: edits.set_panel_properties(self.project, name, symmetric=on),
            f"{'Symmetric' if on else 'Free'} editing of {name}"))
        p.side_changed.connect(lambda name, wrong: self._edit(
            lambda: edits.set_panel_properties(self.project, name, wrong_side=wrong),
            f"{name}: {'wrong' if wrong else 'right'} side out"))
        self.seams.remove.connect(lambda k: self._edit(lambda: edits.remove_seam(self.project, k),
                                                       f"Remove seam {k + 1}"))
        self.seams.flip.connect(lambda k: self._edit(lambda: edits.flip_seam(self.project, k), f"Flip seam {k + 1}"))

    def _menus(self) -> None:
        bar = self.menuBar()
        file = bar.addMenu("&File")
        file.addAction("&New", QKeySequence.StandardKey.New, self.new_blank)
        file.addAction("New from &template...", "Ctrl+Shift+N", self.new_from_template_dialog)
        file.addAction("New from the &design space...", "Ctrl+Alt+N", self.new_from_design_dialog)
        file.addAction("&Open...", QKeySequence.StandardKey.Open, self.open_dialog)
        self.recent_menu = file.addMenu("Open &recent")
        self._fill_recent()
        file.addAction("&Save", QKeySequence.StandardKey.Save, self.save)
        file.addAction("Save &as...", QKeySequence.StandardKey.SaveAs, self.save_as_dialog)
        file.addSeparator()
        file.addAction("&Import GarmentCode or DXF...", "Ctrl+I", self.open_dialog)
        file.addAction("Export garment &OBJ...", "Ctrl+E", self.export_obj_dialog)
        file.addAction("Export &geometry image (EXR)...", self.export_gi_dialog)
        file.addAction("Export &pattern (SVG or DXF)...", self.export_pattern_dialog)
        file.addSeparator()
        file.addAction("&Quit", QKeySequence.StandardKey.Quit, self.close)
        edit = bar.addMenu("&Edit")
        undo, redo = self.undo.createUndoAction(self, "&Undo"), self.undo.createRedoAction(self, "&Redo")
        undo.setShortcut(QKeySequence.StandardKey.Undo)
        redo.setShortcut(QKeySequence.StandardKey.Redo)
        edit.addAction(undo)
        edit.addAction(redo)
        edit.addSeparator()
        edit.addAction("Rotate panel 90 degrees", "R", lambda: self._on_selected(
            lambda n: edits.rotate_panel(self.project, n, 90.0), "Rotate"))
        edit.addAction("Mirror panel", "M", lambda: self._on_selected(
            lambda n: edits.mirror_panel(self.project, n), "Mirror"))
        edit.addAction("Delete panel", "Ctrl+Del", lambda: self._on_selected(
            lambda n: edits.remove_panel(self.project, n), "Delete"))
        edit.addAction("&Sleeve...", "Ctrl+L", self.sleeve_dialog)
        edit.addAction("&Arrange all panels", "Ctrl+Shift+A", self.arrange_all)
        edit.addAction("Suggest s&eams...", "Ctrl+Alt+S", self.suggest_seams_dialog)
        edit.addAction("New drape &seed", "Ctrl+D", lambda: self.commit(
            replace(self.project, seed=self.project.seed + 1), f"Drape seed {self.project.seed + 1}"))
        tools = self.addToolBar("Tools")
        tools.setObjectName("Tools")
        group = QActionGroup(self)
        self.tool_actions: dict[str, QAction] = {}
        for name, key, tip in (("select", "S", "Select, move points, curves and panels"),
                               ("draw", "D", "Draw a panel point by point (drag for a curve)"),
                               ("sew", "W", "Sew an edge to another edge")):
            act = QAction(name.capitalize(), self, checkable=True, shortcut=key, toolTip=tip)
            act.triggered.connect(lambda _=False, n=name: self.canvas.set_tool(n))
            group.addAction(act)
            tools.addAction(act)
            self.tool_actions[name] = act
        self.tool_actions["select"].setChecked(True)
        tools.addSeparator()
        tools.addAction("Sleeve...", self.sleeve_dialog)
        view = bar.addMenu("&View")
        self.wireframe = QAction("&Wireframe", self, checkable=True, toggled=self.viewport.set_wireframe)
        self.seam_overlay = QAction("S&eams in 3D", self, checkable=True, toggled=self.viewport.set_seam_overlay)
        view.addAction(self.wireframe)
        view.addAction(self.seam_overlay)
        show = QAction("Show a&rrangement", self, checkable=True, toggled=self.placement.show_arrangement.setChecked)
        self.placement.show_arrangement.toggled.connect(show.setChecked)
        view.addAction(show)
        tools.addAction(self.wireframe)
        tools.addAction(self.seam_overlay)
        for preset, key in (("front", "1"), ("back", "2"), ("left", "3"), ("right", "4")):
            act = view.addAction(f"{preset.capitalize()} view", key, lambda p=preset: self.viewport.camera(p))
            tools.addAction(act)
        view.addAction("Fit pattern", "F", self.canvas.fit)
        from app.ui.physics import physics_available

        self.refine_action = QAction("Refine with &physics", self, shortcut="Ctrl+P", triggered=lambda: self.refine(),
                                     toolTip="Run the cloth engine from the learned drape (the physics extra)")
        self.refine_action.setEnabled(physics_available())
        if not physics_available():
            self.refine_action.setToolTip("Install the physics extra (pip install diffgi[physics]) to refine drapes")
        edit.addAction(self.refine_action)
        tools.addAction(self.refine_action)

    # -- the document ------------------------------------------------------------------------------------------
    def commit(self, project: Project, text: str, merge_key: Hashable | None = None) -> None:
        """Make ``project`` current as one undoable step (merged with the previous one of the same key)."""
        if project == self.project:
            return
        self.undo.push(ProjectCommand(self._apply, self.project, project, text, merge_key))

    def _edit(self, make: Callable[[], Project], text: str, merge_key: Hashable | None = None) -> None:
        try:
            self.commit(make(), text, merge_key)
        except ValueError as exc:
            self.statusBar().showMessage(str(exc), 6000)

    def _on_selected(self, make: Callable[[str], Project], verb: str) -> None:
        """Apply ``make(selected panel)`` as the edit "``verb`` panel" (once, with errors shown in the status bar)."""
        name = self.canvas.selected_panel()
        if not name:
            self.statusBar().showMessage("Select a panel first", 4000)
            return
        self._edit(lambda: make(name), f"{verb} {name}")

    def _apply(self, project: Project) -> None:
        self.project = project
        flagged = {p.name: q for p in project.pattern.panels if (q := p.problem()) is not None}
        self.canvas.set_project(project, flagged)
        current = self.canvas.selected_panel()
        self.panels.show_project(project, current)
        self.properties.show_panel(project, current)
        self.seams.show_project(project)
        if self._sleeve_dialog is not None and project.template is not None:
            self._sleeve_dialog.set_design(project.template.design)
        if flagged:
            left_out = "; ".join(f"{n} ({q})" for n, q in flagged.items())
            self.statusBar().showMessage(f"Left out of the drape: {left_out}", 8000)
        self._dirty_since_autosave = True
        self._title()
        self.project_applied.emit()
        self._schedule_drape()

    def _select(self, name: str) -> None:
        self.panels.show_project(self.project, name or None)
        self.properties.show_panel(self.project, name or None)

    def set_project(self, project: Project, path: Path | None = None) -> None:
        """Start afresh on ``project`` (a new or opened file): the undo history is cleared."""
        self.undo.clear()
        self.path = path
        self.last_result = self.preview_result = None
        self._apply(project)
        self.undo.setClean()
        self._title()
        self.canvas.fit()

    def _title(self, *_) -> None:
        name = self.path.name if self.path else "untitled"
        try:
            clean = self.undo.isClean()
        except RuntimeError:  # the stack goes first while the window is being destroyed
            return
        self.setWindowTitle(f"{name}{'' if clean else ' *'} - DiffGI Studio")

    # -- tools -------------------------------------------------------------------------------------------------
    def sleeve_dialog(self) -> None:
        from app.ui.dialogs import SleeveDialog

        t = self.project.template
        if t is None or not any("sleeve" in n for n in self.project.pattern.panel_names):
            self.statusBar().showMessage("The sleeve tool works on a template garment with sleeves", 5000)
            return
        if self._sleeve_dialog is None:
            self._sleeve_dialog = SleeveDialog(t.design, self)
            self._sleeve_dialog.changed.connect(self.edit_sleeves)
        self._sleeve_dialog.set_design(t.design)
        self._sleeve_session += 1  # one undo step per opening of the dialog
        self._sleeve_dialog.show()

    def edit_sleeves(self, length: float, width: float, cap: float) -> None:
        """Change the sleeves (one undo step per dialog session); the re-drape keeps the rest in place."""
        self._edit(lambda: edits.edit_sleeves(self.project, length, width, cap)[0], "Sleeve",
                   ("sleeve-tool", self._sleeve_session))

    def showEvent(self, event) -> None:  # noqa: N802 - Qt's name
        super().showEvent(event)
        if not self._shown:
            self._shown = True
            QTimer.singleShot(0, self.canvas.fit)  # once the canvas has its real size

    refined = Signal(object)  # the physics-refined garment (UVMesh), now shown

    def refine(self, settings=None) -> object | None:
        """Refine the last drape with the cloth engine (progress dialog with Cancel); returns the job.

        ``settings``: :class:`~diffgi.garment.drape.DrapeSettings` (default: the refinement schedule).
        """
        from PySide6.QtWidgets import QProgressDialog

        from app.ui.physics import RefineJob

        try:
            learned = self.full_drape()
        except RuntimeError as exc:
            self.statusBar().showMessage(f"Cannot refine: {exc}", 8000)
            return None
        if learned is None:
            if self.preview_result is None:
                self.statusBar().showMessage("Drape first: there is nothing to refine yet", 5000)
            return None
        pattern, _ = self.project.pattern.without_problems()
        job = RefineJob(pattern, self.viewport.body, learned.mesh, settings)
        dialog = QProgressDialog("Refining with physics (the first run compiles the engine)...", "Cancel", 0, 100,
                                 self)
        dialog.setWindowTitle("Refine with physics")
        dialog.setMinimumDuration(0)
        dialog.canceled.connect(job.cancel)
        job.progress.connect(lambda f: dialog.setValue(int(100 * f)))

        def done(mesh) -> None:
            dialog.reset()
            self.last_result, self.preview_result = replace(learned, mesh=mesh), None
            self.viewport.show_garment(mesh, mesh.group_names)
            self.latency.setText(f"refined with physics, {len(mesh.verts_v3)} vertices")
            self.refined.emit(mesh)

        def failed(message: str) -> None:
            dialog.reset()
            self.statusBar().showMessage(f"Physics refinement stopped: {message}", 8000)
            self.drape_failed.emit(message)

        job.finished.connect(done)
        job.failed.connect(failed)
        self._jobs = [j for j in getattr(self, "_jobs", []) if j.thread.isRunning()] + [job]
        job.start()
        return job

    def closeEvent(self, event: QCloseEvent) -> None:  # noqa: N802 - Qt's name
        if not self._may_discard():
            event.ignore()
            return
        if self._stop_full_wait is not None:
            self._stop_full_wait()
        self._autosave_timer.stop()
        self._drape_timer.stop()
        for job in getattr(self, "_jobs", []):
            job.cancel()
            job.wait(30_000)
        self.drapes.shutdown()
        files.remove_autosave()
        self.viewport.close()
        super().closeEvent(event)
