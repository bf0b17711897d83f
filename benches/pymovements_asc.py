"""The alternative in the EyeLink benchmark: pymovements' ASC reader on the same files.

Prints one JSON object per file: {"file", "seconds", "samples"} with the best of `repeat`
runs, or {"file", "error"} when pymovements cannot read it. Run by benches/eyelink.rs.
"""
import json
import os
import sys
import time

os.environ.setdefault("POLARS_MAX_THREADS", "1")
import pymovements as pm  # noqa: E402  (after the thread setting)

repeat = int(sys.argv[1])
for path in sys.argv[2:]:
    best, samples = None, None
    try:
        for _ in range(repeat):
            t = time.perf_counter()
            gaze = pm.gaze.from_asc(path, events=True)
            dt = time.perf_counter() - t
            best = dt if best is None else min(best, dt)
            samples = gaze.samples.height
        print(json.dumps({"file": path, "seconds": best, "samples": samples}), flush=True)
    except Exception as e:  # a file pymovements cannot read is reported, not fatal
        print(json.dumps({"file": path, "error": f"{type(e).__name__}: {e}"[:200]}), flush=True)
