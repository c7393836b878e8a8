"""The file side of the DiffGI Studio window: new, open, save, exports, recent files, autosave and recovery.

:class:`FileActions` is mixed into :class:`~app.ui.main_window.StudioWindow`; it uses
the window's ``project``, ``path``, ``undo``, ``full_drape``, ``preview_result``, ``viewport``, ``canvas``
and ``set_project``. Every write is atomic; an error is shown in a dialog and changes nothing. Exports
write the full-quality drape, never a preview (they wait for it while a preview is shown).
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

from PySide6.QtWidgets import QFileDialog, QMessageBox

from app.model import files
from app.model.project import (
    SUFFIX,
    Project,
    arrange,
    from_template,
    import_pattern,
    load_project,
    save_project,
    sniff_project,
)
from diffgi.garment.body import drafted_on
from diffgi.garment.pattern import Pattern

RECENT_MAX = 8
OPEN_FILTER = "Patterns (*.dgs *.json *.dxf);;DiffGI Studio project (*.dgs);;GarmentCode, NeurIPS'21 or native JSON " \
              "(*.json);;" \
              "DXF-AAMA (*.dxf);;All files (*)"


def empty_project() -> Project:
    """A project with no panels."""
    return Project(Pattern("untitled", ()))


class FileActions:
    """New, open, save, export, recent files and autosave (a mixin of the main window)."""

    import_report = None  # the PatternFile of the last import (units, sizes, warnings)

    # -- files -------------------------------------------------------------------------------------------------
    def _error(self, title: str, message: str) -> None:
        self.errors.append(message)
        QMessageBox.critical(self, title, message)

    def new_blank(self) -> None:
        if self._may_discard():
            self.set_project(empty_project())

    def new_from_template(self, family: str, body=None, design=None) -> None:
        """Replace the pattern by a template (undoable)."""
        from diffgi.garment.templates import Body, Design

        project = from_template(family, body or Body(), design or Design(), seed=self.project.seed)
        self.commit(project, f"New {family} from template")
        self.canvas.fit()

    def new_from_template_dialog(self) -> None:
        from app.ui.dialogs import TemplateDialog

        t = self.project.template
        dialog = TemplateDialog(self, *((t.family, t.body, t.design) if t else ()))
        if dialog.exec():
            self.new_from_template(*dialog.values())

    def new_from_design(self, family: str, variation: int = 0, body=None) -> None:
        """Replace the pattern by design ``variation`` of a design-space family, on ``body`` (default ``Body()``),
        arranged on that body (undoable)."""
        from diffgi.garment.templates import Body
        from diffgi.label_by_pattern import design_for

        body = body or Body()
        pattern = design_for(family, variation, body)
        self.commit(Project(pattern, arrange(pattern), seed=self.project.seed, body=body),
                    f"New {family} (variation {variation})")
        self.canvas.fit()

    def new_from_design_dialog(self) -> None:
        from app.ui.dialogs import DesignDialog

        dialog = DesignDialog(self, body=self.project.body_measurements)
        if dialog.exec():
            self.new_from_design(*dialog.values())

    def open_path(self, path: str | os.PathLike[str], size: str | None = None) -> bool:
        """Open a project, native pattern, GarmentCode/NeurIPS'21 or DXF-AAMA file; on error show it and change
        nothing. A graded DXF file asks which size to open (:meth:`choose_size`) unless ``size`` is given."""
        path = Path(path)
        try:
            if sniff_project(path):
                project, kind, got = load_project(path), "project", None
            else:
                got = import_pattern(path, size)
                if got.sizes and size is None:
                    size = self.choose_size(got.sizes, got.size, path.name)
                    if size is None:
                        return False
                    if size != got.size:
                        got = import_pattern(path, size)
                project, kind = Project(got.pattern, body=drafted_on(got.format)), got.format
        except (ValueError, FileNotFoundError, OSError) as exc:
            self._error("Cannot open", str(exc))
            return False
        if not self._may_discard():
            return False
        self.set_project(project, path if kind == "project" else None)
        self._add_recent(path)
        if got is not None:
            self.import_report = got
            what = f"{kind}, units {got.units}" + (f", size {got.size} of {len(got.sizes)}" if got.sizes else "")
            warned = f"; {len(got.warnings)} warnings: {got.warnings[0]}" if got.warnings else ""
            self.statusBar().showMessage(f"Imported {path.name} ({what}){warned}; Save as to keep it as a project",
                                         10000)
        return True

    def choose_size(self, sizes: list[str], default: str | None, name: str) -> str | None:
        """Ask which size of a graded file to open (``None``: cancelled). Tests replace it."""
        from PySide6.QtWidgets import QInputDialog

        current = sizes.index(default) if default in sizes else 0
        size, ok = QInputDialog.getItem(self, "Open a graded pattern",
                                        f"{name} holds {len(sizes)} sizes. Size to open (the file's sample size "
                                        f"is {default}):", sizes, current, False)
        return size if ok else None

    def open_dialog(self) -> None:
        name, _ = QFileDialog.getOpenFileName(self, "Open", str(self.path.parent if self.path else Path.cwd()),
                                              OPEN_FILTER)
        if name:
            self.open_path(name)

    def save(self) -> bool:
        return self.save_as(self.path) if self.path else self.save_as_dialog()

    def save_as(self, path: str | os.PathLike[str]) -> bool:
        """Write the project (atomically); the file becomes the window's and this session's autosave is removed
        (the saved file holds the work now: a crash after the save offers nothing older)."""
        path = Path(path)
        if path.suffix.lower() != SUFFIX:
            path = path.with_name(path.name + SUFFIX)
        try:
            save_project(path, self.project)
        except OSError as exc:
            self._error("Cannot save", f"{path}: {exc}")
            return False
        try:
            files.remove_autosave()
        except OSError as exc:  # the save itself worked; a stale autosave is only offered again after a crash
            self.statusBar().showMessage(f"Saved {path}, but could not remove the autosave: {exc}", 8000)
        self._dirty_since_autosave = False
        self.path = path
        self.undo.setClean()
        self._add_recent(path)
        self._title()
        self.statusBar().showMessage(f"Saved {path}", 4000)
        return True

    def save_as_dialog(self) -> bool:
        name, _ = QFileDialog.getSaveFileName(self, "Save as", str(self.path or Path.cwd() / f"untitled{SUFFIX}"),
                                              f"DiffGI Studio project (*{SUFFIX})")
        return self.save_as(name) if name else False

    def _drape_to_export(self):
        """The full drape to export (:meth:`full_drape`); ``None`` once the user is told why (or cancelled the wait)."""
        try:
            result = self.full_drape()
        except RuntimeError as exc:
            self._error("Cannot export", str(exc))
            return None
        if result is None and self.preview_result is None:
            self._error("Nothing to export", "There is no drape yet; draw or open a pattern first")
        return result

    def export_obj(self, path: str | os.PathLike[str], with_body: bool = False) -> bool:
        """Write the full-quality drape as OBJ (UVs in pattern cm, one group per panel, optionally the mannequin).

        While a preview is shown the full drape is waited for first (:meth:`full_drape`).
        """
        result = self._drape_to_export()
        if result is None:
            return False
        try:
            files.export_obj(path, result.mesh, self.viewport.body if with_body else None,
                             comment=f"DiffGI Studio: {self.project.pattern.name}, seed {self.project.seed}")
        except (ValueError, OSError) as exc:
            self._error("Cannot export", str(exc))
            return False
        return True

    def export_obj_dialog(self) -> None:
        name, _ = QFileDialog.getSaveFileName(self, "Export garment", "garment.obj", "OBJ (*.obj)")
        if name:
            body = QMessageBox.question(self, "Export garment", "Include the mannequin?") == \
                QMessageBox.StandardButton.Yes
            self.export_obj(name, body)

    def export_gi_dialog(self) -> None:
        result = self._drape_to_export()
        if result is None:
            return
        name, _ = QFileDialog.getSaveFileName(self, "Export geometry image", "garment.exr", "EXR (*.exr)")
        if name:
            try:
                result.gi.save(name)
            except (ValueError, OSError) as exc:
                self._error("Cannot export", str(exc))

    def export_pattern_dialog(self) -> None:
        name, _ = QFileDialog.getSaveFileName(self, "Export pattern", "pattern.svg", "SVG (*.svg);;DXF-AAMA (*.dxf)")
        if name:
            try:
                files.export_pattern(name, self.project)
            except (ValueError, OSError) as exc:
                self._error("Cannot export", str(exc))

    def _may_discard(self) -> bool:
        if self.undo.isClean() or os.environ.get("DIFFGI_STUDIO_NO_PROMPTS"):
            return True
        answer = QMessageBox.question(self, "Unsaved changes", "Discard the unsaved changes?",
                                      QMessageBox.StandardButton.Discard | QMessageBox.StandardButton.Cancel)
        return answer == QMessageBox.StandardButton.Discard

    # recent files live in the app's data folder (so tests can point it elsewhere)
    def recent(self) -> list[str]:
        path = files.studio_home() / "recent.json"
        try:
            return [str(p) for p in json.loads(path.read_text())][:RECENT_MAX]
        except (OSError, ValueError, TypeError):
            return []

    def _add_recent(self, path: Path) -> None:
        from diffgi.atomic import write_text_atomic

        items = [str(path.resolve())] + [p for p in self.recent() if p != str(path.resolve())]
        target = files.studio_home() / "recent.json"
        target.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(target, json.dumps(items[:RECENT_MAX]))
        self._fill_recent()

    def _fill_recent(self) -> None:
        self.recent_menu.clear()
        for p in self.recent():
            self.recent_menu.addAction(Path(p).name, lambda p=p: self.open_path(p)).setToolTip(p)
        self.recent_menu.setEnabled(bool(self.recent()))

    # -- autosave ----------------------------------------------------------------------------------------------
    def autosave(self) -> Path | None:
        """Write the autosave if anything changed since the last one; returns its path (``None``: nothing to write,
        or the write failed, which the status bar says: the next change tries again)."""
        if not self._dirty_since_autosave or self.undo.isClean():
            return None
        self._dirty_since_autosave = False
        try:
            return files.write_autosave(self.project, self.path)
        except (OSError, ValueError) as exc:
            self._dirty_since_autosave = True
            self.statusBar().showMessage(f"Autosave failed: {exc}", 10000)
            return None

    def recover(self, path: str | os.PathLike[str]) -> bool:
        """Open a crashed session's autosave (as unsaved changes to the file it came from), then remove it (the work
        is in this session's autosave first). A file that cannot be read: the error is shown, nothing changes."""
        try:
            project, source, _ = files.recover(path)
        except (ValueError, FileNotFoundError) as exc:
            self._error("Cannot recover", str(exc))
            return False
        return self._open_recovered(Path(path), project, source)

    def _open_recovered(self, path: Path, project: Project, source: str | None) -> bool:
        """Make a recovered project the window's and remove its autosave once this session's autosave holds the
        work (if that write fails, the old one stays and is offered again). A project the window cannot show is
        refused (``False``: the previous project back, the autosave quarantined, the reason shown)."""
        before, before_path = self.project, self.path
        try:
            self.set_project(project, Path(source) if source else None)
        except Exception as exc:  # a project that read but cannot be shown: still never a raw exception
            with contextlib.suppress(Exception):
                self.set_project(before, before_path)
            self._set_aside(path, f"{path}: the recovered project cannot be shown ({type(exc).__name__}: {exc})")
            return False
        self.undo.resetClean()
        self._title()
        self._dirty_since_autosave = True
        if self.autosave() is not None:
            path.unlink(missing_ok=True)
        return True

    def offer_recovery(self) -> int:
        """Offer the autosave of every crashed session, newest first (at start-up, from the event loop).

        One question per autosave: *Yes* opens it (it is then removed, and the older ones wait for the next
        start, as the window holds one project), *No* deletes it (declined work is removed after asking, so it
        is not offered again) and goes on to the next, *Cancel* (or closing the question) keeps this one and the
        rest for the next start. Every autosave is read before the first question: one that cannot be read,
        whatever it holds, is moved to the ``quarantine/`` subfolder (:func:`app.model.files.quarantine`) and
        the reason shown.

        Returns:
            How many autosaves were opened (0 or 1).
        """
        try:
            found = files.recoverable()
        except OSError as exc:
            self._error("Cannot recover", f"{files.autosave_dir()}: {exc}")
            return 0
        readable = []
        for orphan in found:  # all read first: the questions count only what can be recovered
            try:
                readable.append((orphan, *files.recover(orphan)))
            except Exception as exc:  # whatever the file holds, the window starts and the file is set aside
                self._set_aside(orphan, str(exc) if isinstance(exc, ValueError | OSError) else
                                f"{orphan}: {type(exc).__name__}: {exc}")
        for k, (orphan, project, source, when) in enumerate(readable):
            answer = self._ask_recover(source, when, k, len(readable))
            if answer == QMessageBox.StandardButton.Yes:
                if not self._may_discard() or not self._open_recovered(orphan, project, source):
                    return 0
                rest = len(readable) - k - 1
                if rest:
                    self.statusBar().showMessage(f"Recovered the autosave of {when_text(when)}; {rest} older "
                                                 f"autosave{'s' if rest > 1 else ''} will be offered at the next "
                                                 f"start", 10000)
                return 1
            if answer != QMessageBox.StandardButton.No:
                return 0
            orphan.unlink(missing_ok=True)
        return 0

    def _ask_recover(self, source: str | None, when: float, index: int, count: int) -> QMessageBox.StandardButton:
        """Yes (open), No (delete) or Cancel (ask at the next start) for one autosave."""
        of = f" (autosave {index + 1} of {count}, newest first)" if count > 1 else ""
        what = Path(source).name if source else "an unsaved project"
        return QMessageBox.question(
            self, "Recover", f"DiffGI Studio did not close properly{of}. Recover the unsaved work on {what} from "
            f"{when_text(when)}?\n\nYes opens it; No deletes this autosave; Cancel asks again at the next start.",
            QMessageBox.StandardButton.Yes | QMessageBox.StandardButton.No | QMessageBox.StandardButton.Cancel,
            QMessageBox.StandardButton.Yes)

    def _set_aside(self, path: Path, reason: str) -> None:
        """Quarantine an autosave that cannot be recovered (removed if even that fails) and say why."""
        try:
            where = f"it was moved to {files.quarantine(path)}"
        except OSError as move_exc:
            try:
                path.unlink(missing_ok=True)
                where = f"it could not be moved aside ({move_exc}) and was deleted"
            except OSError:
                where = f"it could not be moved aside nor deleted ({move_exc}): remove it by hand"
        reason = reason if len(reason) <= 600 else reason[:600] + "..."
        self._error("Cannot recover", f"{reason}\n\nThe autosave cannot be recovered; {where}.")


def when_text(when: float) -> str:
    """A time (seconds since the epoch) as ``2024-05-01 14:03`` in local time."""
    import time

    try:
        return time.strftime("%Y-%m-%d %H:%M", time.localtime(when))
    except (OverflowError, OSError, ValueError):
        return f"{when:.0f} s after 1970"
