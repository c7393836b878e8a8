"""``diffgi-studio [FILE] [--screenshot PNG] [--quit]``: start DiffGI Studio.

FILE may be a mesh (converted on open) or a geometry image EXR.
``--screenshot`` saves the window once it has shown FILE; ``--quit`` exits then.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    """Run the app; returns the exit code."""
    parser = argparse.ArgumentParser(prog="diffgi-studio", description="DiffGI Studio")
    parser.add_argument("file", nargs="?", type=Path, help="mesh or geometry image to open")
    parser.add_argument("--screenshot", type=Path, help="save a PNG of the window after loading")
    parser.add_argument("--quit", action="store_true", help="exit after loading (and the screenshot)")
    args = parser.parse_args(argv)

    from PySide6.QtCore import QTimer
    from PySide6.QtWidgets import QApplication

    from app.ui.gi_view import GIWindow, load_any

    qapp = QApplication.instance() or QApplication(sys.argv[:1])
    window = GIWindow()
    if args.file is not None:
        try:
            gi = load_any(args.file)
        except (ValueError, FileNotFoundError, OSError) as exc:
            print(f"diffgi-studio: error: {exc}", file=sys.stderr)
            return 2
        window.show_gi(gi, args.file.name)
    window.show()

    def finish() -> None:
        if args.screenshot is not None:
            from diffgi.atomic import atomic_path

            with atomic_path(args.screenshot) as tmp:
                if not window.grab().save(str(tmp), "PNG"):
                    print(f"diffgi-studio: error: cannot write {args.screenshot}", file=sys.stderr)
        if args.quit:
            qapp.quit()

    if args.screenshot is not None or args.quit:
        QTimer.singleShot(300, finish)
    return int(qapp.exec())


if __name__ == "__main__":
    sys.exit(main())
