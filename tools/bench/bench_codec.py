"""Encode + decode time of one message through the frame codec (best of 3 x 1000; classic:
the 10 parts decoded and assembled).

python tools/bench/bench_codec.py LABEL
"""

import sys
import time

import numpy as np

from bilateral.codec import FrameCodec, LinkStats, Message

res = {}
for fd in (True, False):
    c = FrameCodec(fd)
    m = Message(0, 5, 100, np.random.default_rng(0).uniform(-1, 1, 24))
    st = LinkStats()
    best = 1e9
    for _ in range(3):
        t = time.perf_counter()
        for _ in range(1000):
            if fd:
                for i, d in c.encode(m):
                    c.decode_fd(i, d, st)
            else:
                parts = {}
                for i, d in c.encode(m):
                    _, _, part, signals, raw = c.decode_part(i, d, st)
                    parts[part] = (signals, raw)
                c.assemble(0, parts, st)
        best = min(best, (time.perf_counter() - t) / 1000 * 1e6)
    res["fd" if fd else "classic"] = round(best, 1)
print(sys.argv[1] if len(sys.argv) > 1 else "codec", res)
