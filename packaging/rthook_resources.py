"""PyInstaller runtime hook: the bundle's resources/ (weights, mannequin, examples, icons) for diffgi.paths."""

import os
import sys

os.environ.setdefault("DIFFGI_RESOURCES", os.path.join(getattr(sys, "_MEIPASS", os.path.dirname(sys.executable)),
                                                       "resources"))
