#!/usr/bin/env python3
"""Renders docs/scenes/spot-glass-faceted.toml and spot-glass-smooth.toml with `farm render` and writes them side
by side, faceted on the left, as docs/spot-glass.png: the README's picture.

    python3 docs/side_by_side.py [FARM]     # FARM: the farm binary, default target/release/farm

Only the standard library: the two 8-bit RGB PNGs that `farm render` writes are decoded (zlib and the five PNG
row filters), their rows joined, and the result written as one PNG.
"""

import struct
import subprocess
import sys
import tempfile
import zlib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENES = ["spot-glass-faceted.toml", "spot-glass-smooth.toml"]
OUTPUT = ROOT / "docs" / "spot-glass.png"


def chunks(data):
    """The (type, payload) chunks of a PNG file."""
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("not a PNG file")
    offset = 8
    while offset < len(data):
        (length,) = struct.unpack(">I", data[offset : offset + 4])
        kind = data[offset + 4 : offset + 8]
        yield kind, data[offset + 8 : offset + 8 + length]
        offset += 12 + length


def decode(path):
    """(width, height, rows) of an 8-bit RGB, non-interlaced PNG; rows as bytes without filter bytes."""
    header, compressed = None, b""
    for kind, payload in chunks(Path(path).read_bytes()):
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", payload)
        elif kind == b"IDAT":
            compressed += payload
    width, height, depth, colour, _, _, interlace = header
    if (depth, colour, interlace) != (8, 2, 0):
        raise ValueError(f"{path}: not an 8-bit RGB non-interlaced PNG")
    raw = zlib.decompress(compressed)
    stride, rows, previous = 3 * width, [], bytearray(3 * width)
    for y in range(height):
        start = y * (stride + 1)
        kind, row = raw[start], bytearray(raw[start + 1 : start + 1 + stride])
        for x in range(stride):
            left = row[x - 3] if x >= 3 else 0
            up = previous[x]
            up_left = previous[x - 3] if x >= 3 else 0
            if kind == 1:
                row[x] = (row[x] + left) & 0xFF
            elif kind == 2:
                row[x] = (row[x] + up) & 0xFF
            elif kind == 3:
                row[x] = (row[x] + (left + up) // 2) & 0xFF
            elif kind == 4:
                estimate = left + up - up_left
                distances = (abs(estimate - left), abs(estimate - up), abs(estimate - up_left))
                predictor = (left, up, up_left)[distances.index(min(distances))]
                row[x] = (row[x] + predictor) & 0xFF
        rows.append(bytes(row))
        previous = row
    return width, height, rows


def encode(width, height, rows):
    """An 8-bit RGB PNG of the rows, each filtered with filter 0."""

    def chunk(kind, payload):
        checksum = zlib.crc32(kind + payload) & 0xFFFFFFFF
        return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", checksum)

    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    data = zlib.compress(b"".join(b"\x00" + row for row in rows), 9)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", data) + chunk(b"IEND", b"")


def main():
    farm = sys.argv[1] if len(sys.argv) > 1 else str(ROOT / "target" / "release" / "farm")
    images = []
    with tempfile.TemporaryDirectory() as temporary:
        for scene in SCENES:
            output = Path(temporary) / (Path(scene).stem + ".png")
            subprocess.run([farm, "render", str(ROOT / "docs" / "scenes" / scene), "-o", str(output)], check=True)
            images.append(decode(output))
    (width, height, left), (other_width, other_height, right) = images
    if height != other_height:
        raise ValueError("the two renders differ in height")
    OUTPUT.write_bytes(encode(width + other_width, height, [a + b for a, b in zip(left, right)]))
    print(f"wrote {OUTPUT.relative_to(ROOT)}: {width + other_width}x{height}")


if __name__ == "__main__":
    main()
