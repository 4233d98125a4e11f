"""Image and mesh files without their metadata, for de-identified exports.

JPEG files are rewritten segment by segment (every APPn and COM segment and any bytes after
the end-of-image marker dropped, the coded data copied unchanged: the decoded pixels are
bit-identical; only a minimal Adobe APP14 colour-transform flag is kept); PNG keeps only
the chunks that make up the image; TIFF is re-encoded losslessly without any tag besides the
image structure; PLY headers lose their comment and obj_info lines. Each function returns
the cleaned bytes and the names of what it removed (:mod:`bctscan.store._deid` counts them).
"""

from __future__ import annotations

import io

_JPEG = (".jpg", ".jpeg")
_PNG = (".png",)
_TIFF = (".tif", ".tiff")
IMAGE_SUFFIXES = _JPEG + _PNG + _TIFF
_PNG_SIG = b"\x89PNG\r\n\x1a\n"
_PNG_KEEP = {b"IHDR", b"PLTE", b"IDAT", b"IEND", b"tRNS", b"gAMA", b"cHRM", b"sRGB", b"sBIT"}


# -- images ------------------------------------------------------------------------------
def _app_name(marker: int, seg: bytes) -> str:
    body = seg[2:]
    if marker == 0xFE:
        return "COM comment"
    n = marker - 0xE0
    for sig, what in (
        (b"Exif\0", "EXIF"),
        (b"http://ns.adobe.com/xap", "XMP"),
        (b"http://ns.adobe.com/xmp", "XMP"),
        (b"ICC_PROFILE\0", "ICC profile"),
        (b"Photoshop 3.0", "IPTC/Photoshop"),
        (b"JFIF\0", "JFIF"),
        (b"JFXX\0", "JFIF thumbnail"),
        (b"MPF\0", "MPF"),
        (b"Adobe", "Adobe"),
    ):
        if body.startswith(sig):
            return f"APP{n} {what}"
    return f"APP{n}"


def clean_jpeg(data: bytes) -> tuple[bytes, list[str]]:
    """Remove every APPn and COM segment and anything after EOI; copy the rest unchanged.

    A minimal Adobe APP14 colour-transform flag is kept.

    Parameters
    ----------
    data : bytes
        The JPEG file.

    Returns
    -------
    bytes, list of str
        The new file and what was removed (e.g. ``["APP1 EXIF", "COM comment"]``).

    Raises
    ------
    ValueError
        Not a well-formed JPEG (the caller refuses the export).
    """
    if data[:2] != b"\xff\xd8":
        raise ValueError("no JPEG start-of-image marker")
    out, removed, i, n = bytearray(b"\xff\xd8"), [], 2, len(data)
    while True:
        if i >= n or data[i] != 0xFF:
            raise ValueError(f"no segment marker at byte {i}")
        while i < n and data[i] == 0xFF:
            i += 1
        if i >= n:
            raise ValueError("ends inside a marker")
        m = data[i]
        i += 1
        if m == 0xD9:
            out += b"\xff\xd9"
            if i < n:
                removed.append(f"{n - i} bytes after the end of the image")
            return bytes(out), removed
        if 0xD0 <= m <= 0xD7 or m == 0x01:
            out += bytes((0xFF, m))
            continue
        if i + 2 > n:
            raise ValueError("ends inside a segment header")
        length = int.from_bytes(data[i : i + 2], "big")
        if length < 2 or i + length > n:
            raise ValueError(f"segment at byte {i - 2} runs past the end")
        seg = data[i : i + length]
        i += length
        if 0xE0 <= m <= 0xEF or m == 0xFE:
            if m == 0xEE and seg[2:7] == b"Adobe" and length >= 14:
                # keep only the colour transform (it decides how 3/4 channels decode)
                out += b"\xff\xee\x00\x0eAdobe" + seg[7:9] + b"\x00\x00\x00\x00" + seg[13:14]
                if length > 14 or seg[9:13] != b"\x00\x00\x00\x00":
                    removed.append("APP14 Adobe flags")
                continue
            removed.append(_app_name(m, seg))
            continue
        out += bytes((0xFF, m)) + seg
        if m == 0xDA:  # start of scan: entropy-coded data up to the next real marker
            j = i
            while True:
                k = data.find(b"\xff", j)
                if k < 0 or k + 1 >= n:
                    raise ValueError("scan data runs past the end")
                nxt = data[k + 1]
                if nxt == 0x00 or 0xD0 <= nxt <= 0xD7:
                    j = k + 2
                    continue
                if nxt == 0xFF:
                    j = k + 1
                    continue
                break
            out += data[i:k]
            i = k


def clean_png(data: bytes) -> tuple[bytes, list[str]]:
    """Keep only the chunks that define the pixels (see module docstring).

    Parameters
    ----------
    data : bytes
        The PNG file.

    Returns
    -------
    bytes, list of str
        The new file and what was removed (e.g. ``["PNG tEXt chunk"]``).

    Raises
    ------
    ValueError
        Not a well-formed PNG (the caller refuses the export).
    """
    if not data.startswith(_PNG_SIG):
        raise ValueError("no PNG signature")
    out, removed, i, n = bytearray(_PNG_SIG), [], len(_PNG_SIG), len(data)
    while True:
        if i + 8 > n:
            raise ValueError("ends before IEND")
        length = int.from_bytes(data[i : i + 4], "big")
        ctype = data[i + 4 : i + 8]
        end = i + 12 + length
        if end > n:
            raise ValueError(f"chunk {ctype!r} runs past the end")
        if ctype in _PNG_KEEP:
            out += data[i:end]
        else:
            removed.append(f"PNG {ctype.decode('latin-1')} chunk")
        i = end
        if ctype == b"IEND":
            if i < n:
                removed.append(f"{n - i} bytes after IEND")
            return bytes(out), removed


def clean_tiff(data: bytes) -> tuple[bytes, list[str]]:
    """Re-encode a single-page TIFF losslessly (deflate) with no metadata tags.

    Parameters
    ----------
    data : bytes
        The TIFF file.

    Returns
    -------
    bytes, list of str
        The new file and a one-item list saying how many tags were dropped.

    Raises
    ------
    ValueError
        A multi-page TIFF. A file Pillow cannot read raises Pillow's error.
    """
    from PIL import Image

    with Image.open(io.BytesIO(data)) as im:
        if getattr(im, "n_frames", 1) != 1:
            raise ValueError("multi-page TIFF")
        tags = sorted(im.tag_v2.keys()) if hasattr(im, "tag_v2") else []
        fresh = Image.frombytes(im.mode, im.size, im.tobytes())
    buf = io.BytesIO()
    fresh.save(buf, format="TIFF", compression="tiff_adobe_deflate")
    return buf.getvalue(), [f"TIFF re-encoded without its {len(tags)} tags"]


def clean_image(name: str, data: bytes) -> tuple[bytes, list[str]]:
    """Remove the metadata of a JPEG, PNG or TIFF image, chosen by file name.

    Parameters
    ----------
    name : str
        The file name; its suffix picks the format (case ignored).
    data : bytes
        The file.

    Returns
    -------
    bytes, list of str
        The new file and what was removed (see :func:`clean_jpeg`).

    Raises
    ------
    ValueError
        Another format, or a file not well-formed in its own.
    """
    low = name.lower()
    if low.endswith(_JPEG):
        return clean_jpeg(data)
    if low.endswith(_PNG):
        return clean_png(data)
    if low.endswith(_TIFF):
        return clean_tiff(data)
    raise ValueError("not a JPEG, PNG or TIFF file")


def clean_ply(data: bytes) -> tuple[bytes, list[str]]:
    """Drop ``comment`` and ``obj_info`` lines from a PLY header (the body is unchanged).

    Parameters
    ----------
    data : bytes
        The PLY file.

    Returns
    -------
    bytes, list of str
        The new file and, if any were dropped, how many header lines.

    Raises
    ------
    ValueError
        Not a PLY file (no ``ply`` start or no ``end_header``).
    """
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise ValueError("not a PLY file")
    stop = data.index(b"\n", end) + 1 if b"\n" in data[end:] else len(data)
    lines = data[:stop].split(b"\n")
    keep = [ln for ln in lines if not ln.lstrip().startswith((b"comment", b"obj_info"))]
    dropped = len(lines) - len(keep)
    return b"\n".join(keep) + data[stop:], (
        [f"{dropped} PLY header comment line(s)"] if dropped else []
    )
