#!/usr/bin/env python3
"""Counts the frames of Motion-JPEG AVIs that libjpeg-turbo decodes with a warning.

OpenCV 4.6's own Motion-JPEG encoder (what the simulator writes with) drops the last 4 bytes of
a frame's entropy-coded data when that data ends on a 32-bit boundary (opencv/opencv#24171):
libjpeg then warns "premature end of data segment". For each AVI this prints how many of its
frames warn and, when the bundle's reference frame (`camN.png` beside `camN.avi`) is there, the
mean absolute difference from it (the three channels summed, DN) of the frame's last 16x16
block (its last MCU, cut by the image's edge at 1080p) in each warned frame and in the frames before and after it: how much the cut changes.

Usage: tools/mjpeg_warnings.py BUNDLE/cam1.avi [...]
(e.g. over `tools/eval_scenes.sh`'s bundles: `tools/mjpeg_warnings.py $ROADTWIN_EVAL_SCENES/seed*/cam*.avi`;
numpy and Pillow from the project's venv, libturbojpeg from Debian.)
"""
import ctypes
import ctypes.util
import io
import os
import struct
import sys

import numpy as np
from PIL import Image


def jpeg_frames(path):
    """Each `##dc` chunk's JPEG, walking the RIFF chunks (as `formats::avi` does)."""
    data = open(path, "rb").read()
    out, i = [], 12
    stack = [(12, len(data))]
    while stack:
        i, stop = stack.pop()
        while i + 8 <= stop:
            cid, size = data[i:i + 4], struct.unpack("<I", data[i + 4:i + 8])[0]
            body = i + 8
            if cid in (b"LIST", b"RIFF"):
                stack.append((body + size + (size & 1), stop))
                stack.append((body + 4, min(body + size, stop)))
                break
            if cid[2:4] in (b"dc", b"db") and size > 0:
                out.append(data[body:body + size])
            i = body + size + (size & 1)
    return out


def main(paths):
    lib = ctypes.util.find_library("turbojpeg") or "libturbojpeg.so.0"
    tj = ctypes.CDLL(lib)
    tj.tjInitDecompress.restype = ctypes.c_void_p
    tj.tjGetErrorStr2.restype = ctypes.c_char_p
    tj.tjGetErrorStr2.argtypes = [ctypes.c_void_p]
    tj.tjDecompressHeader3.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_ulong] + [
        ctypes.POINTER(ctypes.c_int)] * 4
    tj.tjDecompress2.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_ulong, ctypes.c_void_p,
                                 ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int]
    handle = tj.tjInitDecompress()
    total = warned_total = 0
    for path in paths:
        frames = jpeg_frames(path)
        w, h, sub, cs = (ctypes.c_int() for _ in range(4))
        warned = []
        for k, f in enumerate(frames):
            tj.tjDecompressHeader3(handle, f, len(f), w, h, sub, cs)
            buf = ctypes.create_string_buffer(w.value * h.value * 3)
            if tj.tjDecompress2(handle, f, len(f), buf, w.value, 0, h.value, 0, 0) != 0:
                warned.append((k, tj.tjGetErrorStr2(handle).decode()))
        total += len(frames)
        warned_total += len(warned)
        print(f"{path}: {len(warned)} of {len(frames)} frames warn"
              + (f" ({warned[0][1]})" if warned else ""))
        ref = os.path.splitext(path)[0] + ".png"
        if warned and os.path.exists(ref):
            b = np.asarray(Image.open(ref).convert("RGB")).astype(int)

            def corner(k):
                f = np.asarray(Image.open(io.BytesIO(frames[k])).convert("RGB")).astype(int)
                y0, x0 = (f.shape[0] - 1) // 16 * 16, (f.shape[1] - 1) // 16 * 16
                return np.abs(f - b).sum(2)[y0:, x0:].mean()

            for k, _ in warned:
                near = [corner(j) for j in (k - 1, k + 1) if 0 <= j < len(frames)]
                print(f"  frame {k}: last block {corner(k):.1f} DN from the reference, "
                      f"frames beside it {', '.join(f'{v:.1f}' for v in near)}")
    print(f"all: {warned_total} of {total} frames warn")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
