"""Write the example front views that ``diffgi generate --image`` and the README use.

    python -m training.example_images resources/examples/images --data data/designs --size 128

From the test split (garments no generator trained on): the front normal map of the first dress and of the first
trousers, and the photo-like render of the first top (:func:`training.free_eval.front_view`, the look drawn from the
garment's position), each ``--size`` pixels, in the camera the image pipeline learned: the front view of the ``[-1,
1]`` square of the body frame (metres, centred 1 m above the floor), so a garment sits where it sits on the body.
PNG files, written atomically, and ``README.md`` saying which garment each came from.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

EXAMPLES = (("dress", False, "dress_normals.png"), ("trousers", False, "trousers_normals.png"),
            ("top", True, "top_photo.png"))


def write_examples(out: str | Path, data: str | Path, size: int = 128, split: str = "test",
                   examples: tuple[tuple[str, bool, str], ...] = EXAMPLES) -> list[Path]:
    """Write the examples (see the module docstring; ``examples``: ``(family, photo-like, file name)`` each);
    returns their paths.

    Raises:
        FileNotFoundError: no dataset there.
        ValueError: a family without a garment in the split.
    """
    import OpenImageIO as oiio

    from diffgi.atomic import write_text_atomic
    from diffgi.geometry_image import GeometryImage
    from diffgi.image_io import write_image
    from training.data import garment_folder
    from training.free_eval import _garments, front_view

    data, out = Path(data), Path(out)
    entries = _garments(data, split, ())
    out.mkdir(parents=True, exist_ok=True)
    written, lines = [], []
    for family, photo, name in examples:
        e = next((x for x in entries if x.get("family") == family), None)
        if e is None:
            raise ValueError(f"{data}: no {family} in the {split!r} split")
        gi = GeometryImage.load(garment_folder(data, e) / "gi.exr")
        image = front_view(gi, size, photo, e["position"])
        write_image(out / name, image, oiio.ImageSpec(size, size, 3, oiio.UINT8))
        written.append(out / name)
        kind = "photo-like render (diffuse cloth under a frontal light, plain backdrop)" if photo else "normal map"
        lines.append(f"| `{name}` | {kind} | {family} of the {split} split, manifest entry {e['position']} "
                     f"(`{garment_folder(data, e).name}`) |")
    readme = ["# Example front views", "",
              "Inputs of `diffgi generate --image`, made by `python -m training.example_images` from garments of the "
              "design-space set that no generator trained on. Each is the front view of the `[-1, 1]` square of the "
              "body frame (metres, centred 1 m above the floor; the mannequin faces the camera), "
              f"{size} x {size} pixels, the garment alone on a background: black for a normal map (colours "
              "`(n + 1) / 2`), grey for a photo-like render.", "",
              "| file | kind | garment |", "|---|---|---|", *lines, ""]
    write_text_atomic(out / "README.md", "\n".join(readme))
    return written


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit code."""
    parser = argparse.ArgumentParser(prog="example_images", description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="the folder to write into")
    parser.add_argument("--data", type=Path, required=True, help="the dataset folder (with manifest.json)")
    parser.add_argument("--size", type=int, default=128, help="pixels a side (the image pipeline's own size)")
    parser.add_argument("--split", default="test", choices=["train", "val", "test"])
    args = parser.parse_args(argv)
    try:
        paths = write_examples(args.out, args.data, args.size, args.split)
    except (ValueError, FileNotFoundError) as exc:
        print(f"example_images: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps([str(p) for p in paths]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
