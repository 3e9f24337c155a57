"""Times `facecorpus.register` against `build-corpus register` on one scan.

    python python/bench/register_vs_cli.py SCAN REFERENCE SCAN_LANDMARKS OUT [--threads N] [--repeat K]

Does what the command does (read the scan and the reference, register,
write OUT) and prints, per run, the wall time of the whole job and of the
`register` call alone. Time the command line the same way with
`build-corpus register SCAN --reference REFERENCE --landmarks SCAN_LANDMARKS
--out OUT --threads N` (docs/python.md has the measured figures).
"""

import argparse
import time
from pathlib import Path

t0 = time.perf_counter()
import facecorpus as fc  # noqa: E402

p = argparse.ArgumentParser()
p.add_argument("scan")
p.add_argument("reference")
p.add_argument("landmarks")
p.add_argument("out")
p.add_argument("--threads", type=int, default=None)
p.add_argument("--repeat", type=int, default=1)
a = p.parse_args()
imported = time.perf_counter() - t0
for _ in range(a.repeat):
    t1 = time.perf_counter()
    scan = fc.read_mesh(a.scan)
    ref = fc.read_mesh(a.reference)
    t2 = time.perf_counter()
    r = fc.register(
        scan.vertices, scan.triangles, ref.vertices, ref.triangles,
        a.landmarks, Path(a.reference).with_suffix(".landmarks.json"),
        scan_colours=scan.colours, threads=a.threads,
    )
    t3 = time.perf_counter()
    fc.write_mesh(a.out, r.vertices, ref.triangles)
    t4 = time.perf_counter()
    print(
        f"import {imported * 1e3:.0f} ms, read {(t2 - t1) * 1e3:.0f} ms, register {(t3 - t2) * 1e3:.0f} ms, "
        f"write {(t4 - t3) * 1e3:.0f} ms, job {(t4 - t1) * 1e3:.0f} ms"
    )
