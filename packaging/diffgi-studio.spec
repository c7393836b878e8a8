# PyInstaller spec of the DiffGI Studio desktop bundle (one folder): python -m PyInstaller packaging/diffgi-studio.spec
# Built by packaging/build.sh; check the result with  dist/diffgi-studio/diffgi-studio --self-test
from pathlib import Path

from PyInstaller.utils.hooks import collect_data_files, collect_submodules

ROOT = Path(SPECPATH).parent  # noqa: F821 - PyInstaller defines SPECPATH

hidden = (collect_submodules("diffgi") + collect_submodules("app") + collect_submodules("vtkmodules")
          + collect_submodules("pyvistaqt") + ["diffusers.models.autoencoders.autoencoder_kl",
                                               "transformers.models.dinov2"])
datas = [(str(ROOT / "resources"), "resources")] + collect_data_files("pyvista") + collect_data_files("diffusers")

a = Analysis(  # noqa: F821
    [str(ROOT / "app" / "main.py")],
    pathex=[str(ROOT)],
    datas=datas,
    hiddenimports=hidden,
    runtime_hooks=[str(ROOT / "packaging" / "rthook_resources.py")],
    excludes=["tensorboard", "training", "pytest"],  # pyvista imports matplotlib for its colours
)
pyz = PYZ(a.pure)  # noqa: F821
exe = EXE(pyz, a.scripts, [], exclude_binaries=True, name="diffgi-studio", console=True,  # noqa: F821
          icon=str(ROOT / "resources" / "icons" / "diffgi-studio.png"))
coll = COLLECT(exe, a.binaries, a.datas, name="diffgi-studio")  # noqa: F821
