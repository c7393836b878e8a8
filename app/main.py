"""``diffgi-studio [FILE] [--screenshot PNG] [--quit] [--no-preview]``: start DiffGI Studio.

FILE may be a DiffGI Studio project (``.dgs``), a native pattern, a
GarmentCode specification or a DXF-AAMA file (told apart by content); with
no FILE the window starts on the tee template. ``--screenshot`` saves a
picture of the window once the first full-quality drape is shown; ``--quit`` exits then.
``--no-preview`` drapes each edit once, in full, without the quick one-sample preview first.
Every crashed session's autosave is offered for recovery at start, newest first, once the window is
up (not with ``--quit``); one that cannot be read is moved to the autosave folder's ``quarantine/``.
"""

from __future__ import annotations

import argparse
import functools
import multiprocessing
import os
import sys
from pathlib import Path

FIRST_DRAPE_TIMEOUT_MS = 180_000


def main(argv: list[str] | None = None) -> int:
    """Run the app; returns the exit code."""
    multiprocessing.freeze_support()  # a frozen bundle starts its drape process through this entry point
    parser = argparse.ArgumentParser(prog="diffgi-studio", description="DiffGI Studio: garment patterns with "
                                     "learned 3D drapes")
    parser.add_argument("file", nargs="?", type=Path,
                        help="project, pattern (native, GarmentCode or NeurIPS'21 JSON) or DXF-AAMA/ASTM")
    parser.add_argument("--size", help="the size to open from a graded DXF file (default: its sample size)")
    parser.add_argument("--screenshot", type=Path, help="save a PNG of the window once the first drape is shown")
    parser.add_argument("--quit", action="store_true", help="exit after the first drape (and the screenshot)")
    parser.add_argument("--weights", type=Path, help="a DrapePipeline folder (default: the shipped weights)")
    parser.add_argument("--no-preview", action="store_true",
                        help="no quick one-sample preview before each full-quality drape")
    parser.add_argument("--self-test", action="store_true",
                        help="load the weights, drape the example tee without a window, print a line, exit 0")
    args = parser.parse_args(argv)
    if args.self_test:
        return self_test(args.weights)
    if args.file is not None and not args.file.is_file():
        print(f"diffgi-studio: error: {args.file}: no such file", file=sys.stderr)
        return 2

    from PySide6.QtCore import QTimer
    from PySide6.QtWidgets import QApplication

    from app.model.project import open_any
    from app.ui.main_window import StudioWindow

    qapp = QApplication.instance() or QApplication(sys.argv[:1])
    qapp.setApplicationName("DiffGI Studio")
    from PySide6.QtGui import QIcon

    from diffgi.paths import resources_dir

    qapp.setWindowIcon(QIcon(str(resources_dir() / "icons" / "diffgi-studio.png")))
    factory = None
    if args.weights is not None:  # picklable: the drape process makes the pipeline
        from diffgi.pipeline import DrapePipeline

        factory = functools.partial(DrapePipeline.from_pretrained, args.weights.resolve())
    # DIFFGI_STUDIO_NATIVE_VIEW=0: the 3D view in the main window's surface (for platforms where a native child
    # window misbehaves; edits then cost the GUI thread about twice as much)
    window = StudioWindow(factory, native_view=os.environ.get("DIFFGI_STUDIO_NATIVE_VIEW", "1") != "0",
                          preview=not args.no_preview)
    batch = args.quit or args.screenshot is not None
    if args.file is not None:
        try:
            project, kind = open_any(args.file, args.size)
        except (ValueError, FileNotFoundError, OSError) as exc:
            print(f"diffgi-studio: error: {exc}", file=sys.stderr)
            return 2
        window.set_project(project, args.file if kind == "project" else None)
    else:
        window.new_from_template("tee")
        window.undo.clear()
        window.undo.setClean()
    window.show()
    if not batch:  # from the event loop: whatever an autosave holds, the window is up and the error is shown in it
        QTimer.singleShot(0, window.offer_recovery)
    status = {"code": 0, "done": False}

    def finish(message: str | None = None) -> None:
        if status["done"]:
            return
        status["done"] = True
        if message is not None:
            print(f"diffgi-studio: drape failed: {message}", file=sys.stderr)
            status["code"] = 1
        if args.screenshot is not None:
            from diffgi.atomic import atomic_path

            window.viewport.set_smoothing(True)  # a picture for people: anti-aliased even on software OpenGL
            window.viewport.plotter.render()
            qapp.processEvents()
            args.screenshot.parent.mkdir(parents=True, exist_ok=True)
            with atomic_path(args.screenshot) as tmp:
                if not window.grab().save(str(tmp), "PNG"):
                    print(f"diffgi-studio: error: cannot write {args.screenshot}", file=sys.stderr)
                    status["code"] = 2
        if args.quit:
            window.close()
            qapp.quit()

    if batch:
        window.drape_done.connect(lambda _: QTimer.singleShot(200, finish))
        window.drape_failed.connect(finish)
        QTimer.singleShot(FIRST_DRAPE_TIMEOUT_MS, lambda: finish("no drape within the time limit"))
    code = int(qapp.exec())
    return status["code"] or code


def self_test(weights: Path | None = None) -> int:
    """Load the drape weights in a drape process, as the window does, drape the shipped tee and check the result;
    0 when it works (no window needed)."""
    import time

    import numpy as np

    from diffgi.garment.io.native import load_pattern
    from diffgi.paths import example_pattern
    from diffgi.pipeline import DrapePipeline, default_weights

    example = example_pattern("tee")
    try:
        from app.ui.drape_engine import DrapeRequest
        from app.ui.drape_process import ProcessEngine

        t0 = time.perf_counter()
        pattern = load_pattern(example)
        engine = ProcessEngine(functools.partial(DrapePipeline.from_pretrained, weights))  # as the window drapes
        try:
            _, result = engine.drape(DrapeRequest(1, pattern, 0), lambda description: None)
        finally:
            engine.close()
    except (ValueError, FileNotFoundError, OSError, RuntimeError) as exc:
        print(f"diffgi-studio: self-test failed: {exc}", file=sys.stderr)
        return 1
    mesh = result.mesh
    ok = mesh.group_names == pattern.panel_names and len(mesh.faces_f3) > 0 and np.isfinite(mesh.verts_v3).all()
    print(f"diffgi-studio self-test {'passed' if ok else 'FAILED'}: {example.name} -> {len(mesh.verts_v3)} vertices, "
          f"{len(mesh.group_names)} panels in {(time.perf_counter() - t0) * 1e3:.0f} ms in a drape process (weights "
          f"{weights or default_weights() / 'drape'})")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
