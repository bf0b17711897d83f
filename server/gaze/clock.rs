//! The sample clock (docs/ARCHITECTURE.md, "Gaze"): with samples counted from the video's
//! onset, frame k holds samples ⌊k·rate/fps⌋ ≤ i < ⌊(k+1)·rate/fps⌋. Computed in integers
//! from exact rationals, because in floating point k·(rate/fps) lands just below a whole
//! number often enough to move boundaries (at 24 fps and 1000 Hz frame 195 would start at
//! sample 8124, not 8125). NTSC rates are the rationals they stand for: 29.97 is 30000/1001.

/// A rate as an exact fraction `num / den`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rational {
    pub num: u64,
    pub den: u64,
}

impl Rational {
    /// The fraction a rate in a file or a container stands for: a whole number, an NTSC
    /// rate (n·1000/1001: 23.976, 29.97, 59.94), else the rate to a thousandth.
    pub fn of_rate(rate: f64) -> Rational {
        let whole = rate.round();
        if (rate - whole).abs() < 1e-6 * rate.max(1.0) {
            return Rational {
                num: whole as u64,
                den: 1,
            };
        }
        let ntsc = (rate * 1.001).round();
        if (rate * 1.001 - ntsc).abs() < 1e-3 {
            return Rational {
                num: ntsc as u64 * 1000,
                den: 1001,
            };
        }
        Rational {
            num: (rate * 1000.0).round() as u64,
            den: 1000,
        }
    }

    pub fn as_f64(self) -> f64 {
        self.num as f64 / self.den as f64
    }
}

/// Samples per frame as one fraction, for placing frame boundaries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Clock {
    /// Samples per frame = num / den.
    num: u128,
    den: u128,
}

impl Clock {
    pub fn new(rate_hz: f64, fps: f64) -> Clock {
        let (rate, fps) = (Rational::of_rate(rate_hz), Rational::of_rate(fps));
        Clock {
            num: u128::from(rate.num) * u128::from(fps.den),
            den: u128::from(rate.den) * u128::from(fps.num).max(1),
        }
    }

    /// The first sample (counted from the onset) of frame `k`.
    pub fn frame_start(&self, k: usize) -> usize {
        (k as u128 * self.num / self.den) as usize
    }

    /// The frame sample `i` (counted from the onset) belongs to: the largest k whose start
    /// is at or before it.
    pub fn frame_of(&self, i: usize) -> usize {
        // ⌊k·n/d⌋ ≤ i ⇔ k·n < (i+1)·d ⇔ k ≤ ⌊((i+1)·d − 1) / n⌋.
        (((i as u128 + 1) * self.den - 1) / self.num.max(1)) as usize
    }

    /// Samples per frame, as a float, for display and estimates.
    pub fn samples_per_frame(&self) -> f64 {
        self.num as f64 / self.den as f64
    }

    /// Samples of each of the first `frames` frames.
    pub fn split(&self, frames: usize) -> Vec<usize> {
        (0..frames)
            .map(|k| self.frame_start(k + 1) - self.frame_start(k))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_are_the_fractions_they_stand_for() {
        let r = |x| {
            let q = Rational::of_rate(x);
            (q.num, q.den)
        };
        assert_eq!(r(29.97), (30000, 1001));
        assert_eq!(r(30000.0 / 1001.0), (30000, 1001));
        assert_eq!(r(23.976), (24000, 1001));
        assert_eq!(r(59.94), (60000, 1001));
        assert_eq!(r(25.0), (25, 1));
        assert_eq!(r(1000.0), (1000, 1));
        assert_eq!(r(12.5), (12500, 1000));
    }

    /// Every pair of the usual tracker and video rates, 100,000 frames each, against a
    /// reference that steps the boundaries with an integer quotient and remainder.
    #[test]
    fn boundaries_match_an_integer_reference_for_every_usual_rate_pair() {
        let fps = [
            (23.976, 24000u64, 1001u64),
            (24.0, 24, 1),
            (25.0, 25, 1),
            (29.97, 30000, 1001),
            (30.0, 30, 1),
            (50.0, 50, 1),
            (59.94, 60000, 1001),
            (60.0, 60, 1),
        ];
        let mut float_misses = 0;
        for rate in [250u64, 500, 1000, 2000] {
            for (f, num, den) in fps {
                let clock = Clock::new(rate as f64, f);
                // Frame k starts at ⌊k·rate·den/num⌋: step q, r by rate·den per frame.
                let step = rate * den;
                let (mut q, mut r) = (0u64, 0u64);
                for k in 0..100_000usize {
                    assert_eq!(
                        clock.frame_start(k),
                        q as usize,
                        "{rate} Hz, {f} fps, frame {k}"
                    );
                    assert_eq!(
                        clock.frame_of(q as usize),
                        k,
                        "{rate} Hz, {f} fps, frame {k}"
                    );
                    if q > 0 && clock.frame_start(k) > 0 {
                        assert!(clock.frame_of(q as usize - 1) < k);
                    }
                    float_misses += usize::from((k as f64 * (rate as f64 / f)).floor() as u64 != q);
                    r += step % num;
                    q += step / num + r / num;
                    r %= num;
                }
            }
        }
        assert!(
            float_misses > 0,
            "floating point would have moved some boundaries"
        );
        // The case that showed it: frame 195 at 24 fps and 1000 Hz starts at 8125.
        assert_eq!(Clock::new(1000.0, 24.0).frame_start(195), 8125);
        assert_eq!(Clock::new(1000.0, 30.0).split(6), [33, 33, 34, 33, 33, 34]);
    }
}
