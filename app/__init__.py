"""DiffGI Studio, the desktop app (PySide6 + pyvistaqt) built on :mod:`diffgi`."""
