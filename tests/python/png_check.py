#!/usr/bin/env python3
"""Decode a PNG with only the standard library and print facts about it as JSON.

Used by lp's plot tests (src/plot/png.rs) as a decoder independent of lp's own:
checks the signature and every chunk CRC, inflates IDAT with Python's zlib (which
checks the Adler-32), undoes the five PNG row filters, and prints
{"width", "height", "crc32" (of the raw RGB8 pixels), "n_bytes", "pil_agrees"}.
pil_agrees is null when PIL is not installed, else whether PIL decodes the same
pixels. With --pixels OUT, also writes the decoded pixels (row-major RGB8, no
padding) to OUT, so a test can compare them byte for byte. Only 8-bit RGB,
non-interlaced images (what lp writes) are accepted.

Usage: png_check.py FILE.png [--pixels OUT]
"""
import json
import struct
import sys
import zlib


def paeth(a, b, c):
    p = a + b - c
    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
    if pa <= pb and pa <= pc:
        return a
    return b if pb <= pc else c


def decode(data):
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("not a PNG signature")
    pos, ihdr, idat = 8, None, b""
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        kind = data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + length]
        (crc,) = struct.unpack(">I", data[pos + 8 + length:pos + 12 + length])
        if zlib.crc32(kind + body) != crc:
            raise ValueError(f"bad CRC in chunk {kind!r}")
        if kind == b"IHDR":
            ihdr = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
        elif kind == b"IEND":
            break
        pos += 12 + length
    width, height, depth, color, _, _, interlace = ihdr
    if (depth, color, interlace) != (8, 2, 0):
        raise ValueError(f"unsupported IHDR {ihdr}")
    raw = zlib.decompress(idat)
    stride, bpp = 3 * width, 3
    if len(raw) != height * (stride + 1):
        raise ValueError(f"inflated {len(raw)} bytes, expected {height * (stride + 1)}")
    out, prev = bytearray(), bytearray(stride)
    for r in range(height):
        ftype = raw[r * (stride + 1)]
        line = bytearray(raw[r * (stride + 1) + 1:(r + 1) * (stride + 1)])
        for x in range(stride):
            a = line[x - bpp] if x >= bpp else 0
            b = prev[x]
            c = prev[x - bpp] if x >= bpp else 0
            pred = [0, a, b, (a + b) // 2, paeth(a, b, c)][ftype]
            line[x] = (line[x] + pred) & 0xFF
        out += line
        prev = line
    return width, height, bytes(out)


def main():
    args = sys.argv[1:]
    if len(args) not in (1, 3) or (len(args) == 3 and args[1] != "--pixels"):
        sys.exit(__doc__)
    path = args[0]
    with open(path, "rb") as f:
        width, height, pixels = decode(f.read())
    if len(args) == 3:
        with open(args[2], "wb") as f:
            f.write(pixels)
    try:
        from PIL import Image

        with Image.open(path) as im:
            pil_agrees = im.convert("RGB").tobytes() == pixels
    except ImportError:
        pil_agrees = None
    print(json.dumps({"width": width, "height": height, "crc32": zlib.crc32(pixels),
                      "n_bytes": len(pixels), "pil_agrees": pil_agrees}))


if __name__ == "__main__":
    main()
