"""Camera-native ``sensor_msgs/Image`` encodings to RGB: Bayer mosaics (the raw output of many machine-vision
cameras: FLIR / Point Grey, Basler, Lucid) and packed YUV 4:2:2 (USB and analogue cameras).

- ``bayer_rggb8`` / ``bayer_bggr8`` / ``bayer_gbrg8`` / ``bayer_grbg8`` and their ``16`` forms: the name gives
  the top-left 2x2 cell read row by row; demosaiced bilinearly by kornia's ``raw_to_rgb`` (whose ``CFA`` names
  follow OpenCV's, so ROS's ``rggb`` is kornia's ``CFA.BG``). 16-bit samples keep their top byte, as ``mono16`` does.
- ``yuv422`` (``UYVY``: U Y0 V Y1 for two pixels) and ``yuv422_yuy2`` (``YUYV``: Y0 U Y1 V): BT.601 video range
  (Y 16-235, Cb / Cr 16-240), what ROS's cv_bridge shows; chroma repeated over its two pixels.

Errors are ``ValueError`` s, as in :mod:`.ros_msgs`.
"""
from __future__ import annotations

import numpy as np

from ...errors import fail

__all__ = ["BAYER", "YUV422", "check_bit_depth", "scale16", "low_bits_note", "samples16", "top_byte16",
           "decode_bayer", "decode_yuv422"]

# ROS pattern (top-left cell, row by row) -> kornia's CFA member name
BAYER = {"rggb": "BG", "bggr": "RG", "gbrg": "GR", "grbg": "GB"}
YUV422 = {"yuv422": "uyvy", "uyvy": "uyvy", "UYVY": "uyvy", "yuv422_yuy2": "yuyv", "yuyv": "yuyv", "YUYV": "yuyv"}
# BT.601, video range: [R, G, B] = 1.164 (Y - 16) + M @ [Cb - 128, Cr - 128]
_M601 = np.array([[0.0, 1.596], [-0.391, -0.813], [2.018, 0.0]], np.float32)


def check_bit_depth(bits: int) -> int:
    """``--bit-depth`` as an int, 9-16 (the bits a 16-bit image's data use); anything else is one error."""
    if not 9 <= int(bits) <= 16:
        raise fail(f"--bit-depth must be 9-16 (the bits a 16-bit image's data use), got {bits}", None, None,
                   "--bit-depth")
    return int(bits)


def low_bits_note(top: int, bits: int = 16, read: str = "") -> list[str]:
    """The import's note when 16-bit samples of at most ``top`` leave the top two of ``bits`` bits unused (12-bit
    data read as 16 bits is nearly black), naming the ``--bit-depth`` to import them with; ``read`` says what was
    looked at. No note for ``top < 0`` (no 16-bit image) or brighter data.

    Examples:
        >>> low_bits_note(4095)[0].split(";")[-1]
        ' import again with --bit-depth 12'
        >>> low_bits_note(40000), low_bits_note(-1)
        ([], [])
    """
    if not 0 <= top < 1 << (int(bits) - 2):
        return []
    need = max(9, int(top).bit_length())
    return [f"the 16-bit images hold values up to {top} ({need} bits{read}), so at {bits} bits they read at most "
            f"{100 * (top + 1) / (1 << int(bits)):.0f} % bright; import again with --bit-depth {need}"]


def scale16(v: np.ndarray, bits: int = 16) -> np.ndarray:
    """16-bit samples holding ``bits``-bit data (9-16; a 12-bit sensor's values in the low 12 bits) -> uint8,
    their top 8 bits: ``v >> (bits - 8)``. A sample beyond the ``bits``-bit range is a ValueError.

    Examples:
        >>> scale16(np.array([0, 2048, 4095], np.uint16), 12).tolist()
        [0, 128, 255]
    """
    if not 9 <= int(bits) <= 16:
        raise ValueError(f"the bit depth of 16-bit samples must be 9-16, got {bits}")
    top = int(v.max()) if v.size else 0
    if top >= 1 << int(bits):
        raise ValueError(f"a sample of {top} exceeds the {bits}-bit range (at most {(1 << int(bits)) - 1})")
    return (v >> (int(bits) - 8)).astype(np.uint8)


def samples16(rows: np.ndarray, h: int, w: int, big_endian: bool = False) -> np.ndarray:
    """The ``(h, w)`` uint16 samples stored in ``rows (h, step)`` uint8 (``mono16`` and 16-bit Bayer)."""
    return rows[:, : 2 * w].copy().view(">u2" if big_endian else "<u2").reshape(h, w)


def top_byte16(rows: np.ndarray, h: int, w: int, big_endian: bool = False, bits: int = 16) -> np.ndarray:
    """The ``(h, w)`` uint8 top bytes of ``bits``-bit samples stored as 16 bits in ``rows (h, step)`` uint8
    (:func:`samples16`, :func:`scale16`)."""
    return scale16(samples16(rows, h, w, big_endian), bits)


def decode_bayer(rows: np.ndarray, encoding: str, h: int, w: int, big_endian: bool = False,
                 bits: int = 16) -> np.ndarray:
    """A Bayer mosaic (``rows (h, step)`` uint8, ``encoding`` like ``bayer_rggb8``) -> ``(h, w, 3)`` uint8 RGB
    (``bits``: the data's bit depth in 16-bit mosaics).

    Examples:
        >>> m = np.tile(np.array([[200, 100], [100, 50]], np.uint8), (2, 2))  # R G / G B, a flat colour
        >>> decode_bayer(m, "bayer_rggb8", 4, 4)[1, 1].tolist()
        [200, 100, 50]
    """
    import torch
    from kornia.color import CFA, raw_to_rgb

    pat, depth = encoding[len("bayer_"):len("bayer_") + 4], encoding[len("bayer_") + 4:]
    if not encoding.startswith("bayer_") or pat not in BAYER or depth not in ("8", "16"):
        raise ValueError(f"Bayer encoding '{encoding}' is not one of bayer_{{{', '.join(BAYER)}}}{{8,16}}")
    if h % 2 or w % 2:
        raise ValueError(f"a Bayer image needs an even width and height, got {w}x{h}")
    v = top_byte16(rows, h, w, big_endian, bits) if depth == "16" else rows[:, :w]
    x = torch.from_numpy(np.ascontiguousarray(v, np.float32) / 255.0)[None, None]
    rgb = raw_to_rgb(x, CFA[BAYER[pat]])[0].clamp_(0, 1).permute(1, 2, 0).numpy()
    return np.ascontiguousarray(np.rint(rgb * 255.0).astype(np.uint8))


def decode_yuv422(rows: np.ndarray, encoding: str, h: int, w: int) -> np.ndarray:
    """Packed YUV 4:2:2 (``rows (h, step)`` uint8; ``yuv422`` = UYVY, ``yuv422_yuy2`` = YUYV) -> ``(h, w, 3)`` uint8.

    Examples:
        >>> white_black = np.array([[128, 235, 128, 16]], np.uint8)  # UYVY: one chroma pair, Y 235 then 16
        >>> decode_yuv422(white_black, "yuv422", 1, 2).tolist()
        [[[255, 255, 255], [0, 0, 0]]]
    """
    order = YUV422.get(encoding)
    if order is None:
        raise ValueError(f"YUV encoding '{encoding}' is not one of {', '.join(YUV422)}")
    if w % 2:
        raise ValueError(f"a YUV 4:2:2 image needs an even width, got {w}")
    q = rows[:, : 2 * w].reshape(h, w // 2, 4).astype(np.float32)
    u, y0, v, y1 = (q[..., i] for i in ((0, 1, 2, 3) if order == "uyvy" else (1, 0, 3, 2)))
    y = np.stack([y0, y1], -1).reshape(h, w)
    c = np.repeat(np.stack([u, v], -1) - 128.0, 2, axis=1)  # (h, w, 2): Cb, Cr per pixel
    rgb = 1.164 * (y[..., None] - 16.0) + c @ _M601.T
    return np.ascontiguousarray(np.clip(np.rint(rgb), 0, 255).astype(np.uint8))
