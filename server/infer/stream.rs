//! A robot's stream: one frame of 28 features at a time, the last 30 kept, so every frame
//! once the window is full gives a decision.

use std::collections::VecDeque;

use crate::learn::WINDOW;
use crate::scene::FEATURES;

#[derive(Default)]
pub struct Stream {
    frames: VecDeque<[f32; FEATURES]>,
    /// Frames received so far.
    pub received: u64,
}

impl Stream {
    /// Adds a frame; once 30 exist, the window of the last 30 (flattened), else none.
    pub fn push(&mut self, frame: [f32; FEATURES]) -> Option<Vec<f32>> {
        if self.frames.len() == WINDOW {
            self.frames.pop_front();
        }
        self.frames.push_back(frame);
        self.received += 1;
        (self.frames.len() == WINDOW).then(|| self.frames.iter().flatten().copied().collect())
    }

    /// Frames still needed before the first decision.
    pub fn missing(&self) -> usize {
        WINDOW - self.frames.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_window_is_the_last_30_frames_in_order() {
        let mut s = Stream::default();
        for k in 0..29 {
            assert!(s.push([k as f32; FEATURES]).is_none());
        }
        assert_eq!(s.missing(), 1);
        let w = s.push([29.0; FEATURES]).unwrap();
        assert_eq!((w[0], w[WINDOW * FEATURES - 1]), (0.0, 29.0));
        let w = s.push([30.0; FEATURES]).unwrap();
        assert_eq!((w[0], w[FEATURES], w.len()), (1.0, 2.0, WINDOW * FEATURES));
        assert_eq!(s.received, 31);
    }
}
