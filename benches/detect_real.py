"""Detection on a real RealSense frame: depth image in, ranked grasps out (issue 24 target: ≤ 1 s).

The frame is GraspNet-1Billion's example (graspnet-baseline ``doc/example_data``:
a D435 at 1280 x 720, 9 household objects on a table, with the workspace mask;
``$GDIL_REAL_DATA/graspnet-example``, default ``/work/shared/data``, with
``intrinsics.txt`` holding meta.mat's K). It is not committed; the script says
so and exits when it is absent.

Each repetition times the stages of ``gdil detect --depth … --mask …`` (no colour
plot): reading the files, fitting the table frame, segmenting the objects, and
the manipulability–GMM detection, as wall time and as this process's CPU time
(the machine is shared: CPU time is the steadier figure; the ratio of the two
says how loaded it was). It also scores the objects found against the frame's
9 ground-truth object centres (meta.mat ``poses``, in the camera frame): an
object counts as found when a detection's centroid lies within 4 cm of it in
the table plane.

Usage: ``python benches/detect_real.py [--repeat 3] [--threads 1] [--method organized [--color]]``
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

REAL = Path(os.environ.get("GDIL_REAL_DATA", "/work/shared/data")) / "graspnet-example"


def _clock():
    return time.perf_counter(), time.process_time()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1, help="RAYON_NUM_THREADS (default 1)")
    ap.add_argument("--method", choices=("euclidean", "organized"), default="euclidean")
    ap.add_argument("--color", action="store_true", help="give the segmenter the colour image")
    args = ap.parse_args(argv)
    os.environ["RAYON_NUM_THREADS"] = str(args.threads)
    if not (REAL / "depth.png").exists():
        print(f"no real frame at {REAL} (see the module doc); nothing measured")
        return 0
    import numpy as np
    from gdil.experiments.factory import build_gdil
    from gdil.io.images import read_image_frame
    from gdil.io.recorded import RecordedEnvironment
    from gdil.perception import PerceptionConfig

    loop = build_gdil()
    rows = []
    for _ in range(args.repeat + 1):  # the first is a warm-up (imports, caches)
        t = [_clock()]
        frame, table = read_image_frame(
            REAL / "depth.png",
            REAL / "intrinsics.txt",
            mask=REAL / "workspace_mask.png",
            color=REAL / "color.png" if args.color else None,
        )
        t.append(_clock())
        env = RecordedEnvironment(frame, PerceptionConfig(table_height=0.0, method=args.method))
        obs = env.observe()
        t.append(_clock())
        det = loop.detector.detect(obs.objects, env.arm_q(), table_z=obs.table_height)
        t.append(_clock())
        rows.append([(b[0] - a[0], b[1] - a[1]) for a, b in zip(t[:-1], t[1:], strict=True)])
    rows = np.array(rows[1:])  # (repeat, stage, wall/cpu)
    med = np.median(rows, axis=0)
    names = ["read files + table frame", "segmentation", "grasp detection"]
    print(
        f"GraspNet example (1280 x 720, 9 objects), {args.method} segmentation"
        f"{' with colour' if args.color else ''}, {args.repeat} runs, median, "
        f"RAYON_NUM_THREADS={args.threads}:"
    )
    print("| stage | wall (s) | CPU (s) |")
    print("|---|---:|---:|")
    for n, (w, c) in zip(names, med, strict=True):
        print(f"| {n} | {w:.3f} | {c:.3f} |")
    tot = med.sum(axis=0)
    print(f"| **total** | **{tot[0]:.3f}** | **{tot[1]:.3f}** |")
    # the 9 objects' centres (camera frame) in the table-frame base
    import scipy.io

    meta = scipy.io.loadmat(REAL / "meta.mat")
    centres = meta["poses"][:, 3, :].T
    base = (frame.T_base_cam @ np.c_[centres, np.ones(len(centres))].T).T[:, :3]
    cents = [o.points.mean(axis=0) for o in det.objects]
    found = sum(any(np.hypot(*(c[:2] - b[:2])) < 0.04 for c in cents) for b in base)
    print(
        f"{len(det.objects)} detections, {len(det.order)} graspable; {found} of "
        f"{len(base)} objects have a detection within 4 cm of their centre"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
