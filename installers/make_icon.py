"""Render assets/icons/bctscan.svg into a Windows .ico or a macOS .icns (several sizes).

Usage: python installers/make_icon.py OUT.ico|OUT.icns   (needs PySide6 and Pillow)
"""

from __future__ import annotations

import io
import os
import sys
from pathlib import Path

SVG = Path(__file__).resolve().parent.parent / "assets" / "icons" / "bctscan.svg"
SIZES = {".ico": [16, 24, 32, 48, 64, 128, 256], ".icns": [16, 32, 64, 128, 256, 512, 1024]}


def render(size: int):
    """The SVG drawn on a transparent square of ``size`` px, as a Pillow RGBA image."""
    from PIL import Image
    from PySide6.QtCore import QBuffer, QIODevice, Qt
    from PySide6.QtGui import QImage, QPainter
    from PySide6.QtSvg import QSvgRenderer

    svg = QSvgRenderer(str(SVG))
    if not svg.isValid():
        raise SystemExit(f"cannot read {SVG}")
    img = QImage(size, size, QImage.Format.Format_ARGB32)
    img.fill(Qt.GlobalColor.transparent)
    painter = QPainter(img)
    painter.setRenderHint(QPainter.RenderHint.Antialiasing)
    svg.render(painter)
    painter.end()
    buf = QBuffer()
    buf.open(QIODevice.OpenModeFlag.WriteOnly)
    img.save(buf, "PNG")
    return Image.open(io.BytesIO(bytes(buf.data()))).convert("RGBA")


def main(argv: list[str]) -> int:
    if len(argv) != 1 or Path(argv[0]).suffix not in SIZES:
        print(__doc__.strip().splitlines()[-1], file=sys.stderr)
        return 2
    out = Path(argv[0])
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from PySide6.QtGui import QGuiApplication

    app = QGuiApplication.instance() or QGuiApplication([])  # noqa: F841 - QPainter needs it
    sizes = SIZES[out.suffix]
    big = render(max(sizes))
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix == ".ico":
        big.save(out, format="ICO", sizes=[(s, s) for s in sizes])
    else:
        big.save(out, format="ICNS")
    print(f"wrote {out} ({', '.join(map(str, sizes))} px)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
