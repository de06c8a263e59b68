#!/usr/bin/env python3
"""Writes a large equirect map for the sizes measurement (docs/SIZES.md): the shipped courtyard
(1024x512 Radiance RGBE) repeated N x N times, as flat RGBE scanlines. Standard library only.

usage: tile_map.py SRC.hdr DST.hdr N
"""
import sys


def read_rgbe(path):
    data = open(path, "rb").read()
    end = data.index(b"\n\n") + 2
    line_end = data.index(b"\n", end)
    fields = data[end:line_end].split()
    assert fields[0] == b"-Y" and fields[2] == b"+X", "only -Y H +X W maps"
    h, w = int(fields[1]), int(fields[3])
    pos = line_end + 1
    rows = []
    for _ in range(h):
        assert data[pos] == 2 and data[pos + 1] == 2, "new run-length scanlines only"
        pos += 4
        channels = []
        for _ in range(4):
            out = bytearray()
            while len(out) < w:
                n = data[pos]
                pos += 1
                if n > 128:
                    out += bytes([data[pos]]) * (n - 128)
                    pos += 1
                else:
                    out += data[pos:pos + n]
                    pos += n
            channels.append(out)
        row = bytearray(4 * w)
        for c in range(4):
            row[c::4] = channels[c]
        rows.append(bytes(row))
    return w, h, rows


def main():
    src, dst, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
    w, h, rows = read_rgbe(src)
    with open(dst, "wb") as f:
        f.write(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y %d +X %d\n" % (h * n, w * n))
        for _ in range(n):
            for row in rows:
                f.write(row * n)


if __name__ == "__main__":
    main()
