//! The eye behind the policy: 1000 Hz samples that fixate the looks' points with tremor,
//! jump between them with main-sequence saccades, close for blinks, drop out for tracking
//! loss and drift slowly; and the EyeLink events (fixations, saccades, blinks) of that
//! trace, as the tracker's parser would mark them.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, LogNormal, Normal};

use super::policy::{Look, Params};
use super::script::Pose;
use crate::eyelink::{Event, Eye, EyeTrack};

/// Screen pixels per degree of visual angle for the study's set-up (a 1920-pixel-wide
/// screen about 48° wide at the viewing distance).
pub const PX_PER_DEG: f32 = 40.0;
/// Before the video starts and after it ends, the block records this long (ms).
pub const LEAD_MS: usize = 500;

/// One block's trace: samples from the block start, the video onset's sample index, and
/// whether each sample is valid.
pub struct Trace {
    pub track: EyeTrack,
    pub onset: usize,
    pub fixations: Vec<(usize, usize)>,
    pub saccades: Vec<(usize, usize)>,
    pub blinks: Vec<(usize, usize)>,
}

/// Gap intervals (start, end exclusive) of a Poisson process of events per minute with
/// log-normal durations around `median_ms`.
fn gaps(
    rng: &mut ChaCha8Rng,
    n: usize,
    rate_hz: f64,
    per_min: f64,
    median_ms: f64,
    sigma: f64,
) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    if per_min <= 0.0 {
        return out;
    }
    let mean_gap = 60.0 * rate_hz / per_min;
    let length = LogNormal::new((median_ms * rate_hz / 1000.0).ln(), sigma).expect("finite");
    let mut t = 0.0;
    loop {
        t += -mean_gap * (1.0 - rng.random::<f64>()).ln();
        let start = t as usize;
        if start >= n {
            return out;
        }
        let len = (length.sample(rng) as usize).max(20);
        out.push((start, (start + len).min(n)));
        t += len as f64;
    }
}

/// Samples for one video: `looks` over `poses` (one per frame), at `rate_hz`, `fps`.
/// `drift` is the offset already reached at the block start and the one at its end.
pub fn trace(
    rng: &mut ChaCha8Rng,
    params: &Params,
    looks: &[Look],
    poses: &[[Pose; 4]],
    rate_hz: f64,
    fps: f64,
    drift: ((f32, f32), (f32, f32)),
) -> Trace {
    let lead = LEAD_MS * rate_hz as usize / 1000;
    let frames = poses.len();
    let clock = crate::gaze::clock::Clock::new(rate_hz, fps);
    let video = clock.frame_start(frames);
    let n = lead * 2 + video;
    let frame_start = |k: usize| lead + clock.frame_start(k);
    let frame_of = |i: usize| -> Option<usize> {
        (lead..lead + video)
            .contains(&i)
            .then(|| clock.frame_of(i - lead))
    };
    // The gaze target of every sample, without noise: the look of its frame; before and
    // after the video the fixation cross in the centre.
    let mut look_at = vec![0usize; frames];
    let mut j = 0;
    for (k, slot) in look_at.iter_mut().enumerate() {
        while j + 1 < looks.len() && looks[j + 1].frame as usize <= k {
            j += 1;
        }
        *slot = j;
    }
    let centre = (960.0f32, 540.0f32);
    let target = |i: usize| -> (f32, f32) {
        match frame_of(i) {
            Some(k) => looks[look_at[k]].aim.point(&poses[k]).unwrap_or(centre),
            None => centre,
        }
    };
    let mut x = vec![0f32; n];
    let mut y = vec![0f32; n];
    for i in 0..n {
        let (tx, ty) = target(i);
        x[i] = tx;
        y[i] = ty;
    }
    // Saccades: each change of look moves the eye in a smooth main-sequence jump centred
    // on the frame boundary where the look begins.
    let mut saccades = Vec::new();
    let mut starts: Vec<usize> = looks
        .iter()
        .skip(1)
        .map(|l| frame_start(l.frame as usize))
        .collect();
    starts.insert(0, lead);
    starts.push(lead + video);
    for (w, &at) in starts.iter().enumerate() {
        let (from, to) = (target(at.saturating_sub(1)), target(at));
        let amplitude = ((to.0 - from.0).hypot(to.1 - from.1)) / PX_PER_DEG;
        if amplitude < 0.3 {
            continue;
        }
        let duration = ((21.0 + 2.2 * amplitude) * rate_hz as f32 / 1000.0).round() as usize;
        let lo = starts.get(w.wrapping_sub(1)).copied().unwrap_or(0);
        let s = at.saturating_sub(duration / 2).max(lo);
        let e = (s + duration).min(n);
        for i in s..e {
            let t = (i - s) as f32 / duration as f32;
            let p = 0.5 - 0.5 * (std::f32::consts::PI * t).cos();
            let end = target(e.min(n - 1));
            x[i] = from.0 + (end.0 - from.0) * p;
            y[i] = from.1 + (end.1 - from.1) * p;
        }
        saccades.push((s, e));
    }
    // Tremor (an AR(1) process), drift, and the eye's own gaps.
    let tremor = Normal::new(0.0f32, 0.8).expect("finite");
    let (mut nx, mut ny) = (0f32, 0f32);
    for i in 0..n {
        nx = 0.95 * nx + tremor.sample(rng);
        ny = 0.95 * ny + tremor.sample(rng);
        let f = i as f32 / n as f32;
        x[i] += nx + drift.0.0 + (drift.1.0 - drift.0.0) * f;
        y[i] += ny + drift.0.1 + (drift.1.1 - drift.0.1) * f;
        x[i] = (x[i] * 10.0).round() / 10.0;
        y[i] = (y[i] * 10.0).round() / 10.0;
    }
    let blinks = gaps(
        rng,
        n,
        rate_hz,
        params.blinks_per_min,
        params.blink_ms,
        0.35,
    );
    let losses = gaps(rng, n, rate_hz, params.losses_per_min, params.loss_ms, 0.6);
    let mut pupil: Vec<f32> = (0..n)
        .map(|i| 950.0 + 80.0 * ((i as f32) / 3000.0).sin())
        .collect();
    let mut missing = vec![false; n];
    for &(s, e) in blinks.iter().chain(&losses) {
        missing[s..e].fill(true);
    }
    for i in 0..n {
        if missing[i] {
            x[i] = f32::NAN;
            y[i] = f32::NAN;
            pupil[i] = 0.0;
        } else {
            pupil[i] = pupil[i].round();
        }
    }
    // Fixations: the stretches between saccades and gaps, as the tracker reports them.
    let mut busy = missing.clone();
    for &(s, e) in &saccades {
        for b in busy.iter_mut().take(e).skip(s) {
            *b = true;
        }
    }
    let mut fixations = Vec::new();
    let mut i = 0;
    while i < n {
        if busy[i] {
            i += 1;
            continue;
        }
        let s = i;
        while i < n && !busy[i] {
            i += 1;
        }
        if i - s >= 40 {
            fixations.push((s, i));
        }
    }
    let saccades = saccades
        .into_iter()
        .filter(|&(s, e)| !missing[s..e].iter().any(|m| *m))
        .collect();
    Trace {
        track: EyeTrack { x, y, pupil },
        onset: lead,
        fixations,
        saccades,
        blinks,
    }
}

/// Events of a trace in tracker time, `start` being the block's first sample's time.
pub fn events(trace: &Trace, start: f64, rate_hz: f64) -> (Vec<Event>, Vec<Event>, Vec<Event>) {
    let period = 1000.0 / rate_hz;
    let t = |i: usize| start + i as f64 * period;
    let mean = |s: usize, e: usize, v: &[f32]| {
        let ok: Vec<f32> = v[s..e].iter().copied().filter(|x| !x.is_nan()).collect();
        ((ok.iter().sum::<f32>() / ok.len().max(1) as f32) * 10.0).round() / 10.0
    };
    let event = |(s, e): (usize, usize), x: f32, y: f32| Event {
        eye: Eye::Right,
        start: t(s),
        end: t(e - 1),
        x,
        y,
    };
    let fixations = trace
        .fixations
        .iter()
        .map(|&(s, e)| {
            event(
                (s, e),
                mean(s, e, &trace.track.x),
                mean(s, e, &trace.track.y),
            )
        })
        .collect();
    let saccades = trace
        .saccades
        .iter()
        .map(|&(s, e)| event((s, e), trace.track.x[e - 1], trace.track.y[e - 1]))
        .collect();
    let blinks = trace
        .blinks
        .iter()
        .map(|&(s, e)| event((s, e), f32::NAN, f32::NAN))
        .collect();
    (fixations, saccades, blinks)
}
