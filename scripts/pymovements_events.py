"""Reference fixations for gazelab's event detection, computed by pymovements.

For each EyeLink file given, pymovements reads the samples; each evenly spaced stretch of
them (a recording block, or the part of one between dropped samples) is converted to
degrees of visual angle (pix2deg), given velocities by pymovements' five-point rule
(pos2vel 'fivepoint') and searched for fixations with its I-VT and I-DT implementations,
on one eye, as gazelab searches each stretch. The output (JSON on
stdout) is what `fixtures/eyelink/pymovements_events.json` holds and what the tests of
`gaze::fixations` compare gazelab's detection with, file by file.

    python3 -m venv /var/tmp/pm && /var/tmp/pm/bin/pip install pymovements==0.28.0
    /var/tmp/pm/bin/python scripts/pymovements_events.py fixtures/eyelink/*.asc \
        fixtures/eyelink/generated/*.asc > fixtures/eyelink/pymovements_events.json
"""
import json
import os
import sys

os.environ.setdefault("POLARS_MAX_THREADS", "1")
import numpy as np  # noqa: E402
import pymovements as pm  # noqa: E402

# The geometry of gazelab's default labelling rule: a 531 mm wide 16:9 screen at 60 cm,
# 1920 × 1080 pixels (square pixels: 298.7 mm high).
SCREEN = dict(screen_width_px=1920, screen_height_px=1080, screen_width_cm=53.1,
              screen_height_cm=53.1 * 1080 / 1920, distance_cm=60.0, origin="upper left")
# 50 °/s rather than pymovements' 20 or Tobii's 30: the synthetic eye's tremor (about
# 0.065°, noisier than an EyeLink's) alone moves faster than 30 °/s at 1000 Hz often enough
# to cut its fixations in two; at 50 °/s I-VT finds 95 % of the tracker's fixation time.
IVT = dict(velocity_threshold=50.0, minimum_duration=100)
IDT = dict(dispersion_threshold=1.0, minimum_duration=100)


def spans(events):
    frame = events.frame
    return [[float(a), float(b)] for a, b in zip(frame["onset"], frame["offset"])]


out = {"pymovements": pm.__version__, "screen": SCREEN, "ivt": IVT, "idt": IDT, "files": []}
for path in sys.argv[1:]:
    entry = {"file": os.path.relpath(path)}
    try:
        gaze = pm.gaze.from_asc(path)
        rate = gaze.experiment.sampling_rate if gaze.experiment else None
        if not rate:
            times = gaze.samples["time"].to_numpy()
            rate = 1000.0 / float(np.median(np.diff(times)))
        experiment = pm.Experiment(sampling_rate=rate, **SCREEN)
        time = gaze.samples["time"].to_numpy()
        steps = np.diff(time)
        step = float(np.median(steps)) if len(steps) else 1.0
        cuts = [0] + [int(i) + 1 for i in np.where(np.abs(steps - step) > 1e-9)[0]] + [len(time)]
        entry.update(rate_hz=rate, samples=int(len(time)), stretches=len(cuts) - 1,
                     ivt=[], idt=[])
        for a, b in zip(cuts, cuts[1:]):
            part = pm.Gaze(samples=gaze.samples.slice(a, b - a), experiment=experiment)
            part.pix2deg()
            part.pos2vel(method="fivepoint")
            t = part.samples["time"].to_numpy()
            position = np.array(part.samples["position"].to_list(), dtype=float)
            velocity = np.array(part.samples["velocity"].to_list(), dtype=float)
            # The right eye where there are two (gazelab's columns 2 and 3), else the one.
            entry["eye"] = "right" if position.shape[1] == 4 else "mono"
            cols = slice(2, 4) if position.shape[1] == 4 else slice(0, 2)
            entry["ivt"] += spans(pm.events.ivt(velocities=velocity[:, cols], timesteps=t, **IVT))
            if b - a < 2:
                continue
            try:
                entry["idt"] += spans(pm.events.idt(positions=position[:, cols], timesteps=t, **IDT))
            except (TypeError, ValueError) as e:  # I-DT wants whole-number times
                entry["idt_error"] = f"{type(e).__name__}: {e}"
    except Exception as e:  # a file pymovements cannot read is said, not fatal
        entry["error"] = f"{type(e).__name__}: {e}"[:300]
    out["files"].append(entry)
json.dump(out, sys.stdout, indent=1)
print()
