//! The GEMM shapes of the LSTM's backward pass through time, read as stored against read
//! through a transposed view: `dh(t−1) = dgates(t) · Uᵀ` at a part's rows (10 at batch 20
//! on two threads, 20 on one, 64 in a piece of a larger batch), k = 4·64, n = 64; and, for
//! comparison, the pass's large GEMMs over every step at once, where the view costs little.
//! One thread, best of five rounds of at least 0.2 s each. `cargo bench --bench gemm`.

use std::time::Instant;

use gazelab::learn::cpu::{gemm, transpose};

/// Microseconds per call of `f`, the best of five rounds.
fn time(mut f: impl FnMut()) -> f64 {
    f();
    (0..5)
        .map(|_| {
            let started = Instant::now();
            let mut calls = 0u32;
            while started.elapsed().as_secs_f64() < 0.2 {
                f();
                calls += 1;
            }
            started.elapsed().as_secs_f64() * 1e6 / f64::from(calls)
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() {
    println!("| m | k | n | through Bᵀ's view µs | GFLOP/s | B laid out µs | GFLOP/s | speed-up |");
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (m, k, n) in [
        (10, 256, 64),
        (20, 256, 64),
        (64, 256, 64),
        (600, 256, 28),
        (600, 256, 64),
    ] {
        let a: Vec<f32> = (0..m * k).map(|i| (i % 7) as f32 * 0.01).collect();
        // B as the LSTM stores it: n × k (the recurrent kernel, hidden × 4·hidden).
        let b: Vec<f32> = (0..n * k).map(|i| (i % 5) as f32 * 0.01).collect();
        let b_t = transpose(&b, n, k);
        let mut dst = vec![0f32; m * n];
        let viewed = time(|| gemm(&mut dst, n, &a, false, &b, true, (m, k, n), false));
        let first = dst.clone();
        let laid_out = time(|| gemm(&mut dst, n, &a, false, &b_t, false, (m, k, n), false));
        assert!(
            first
                .iter()
                .zip(&dst)
                .all(|(x, y)| (x - y).abs() <= 1e-4 * x.abs().max(1.0)),
            "both read the same product"
        );
        let gflops = |us: f64| 2.0 * (m * k * n) as f64 / us / 1e3;
        println!(
            "| {m} | {k} | {n} | {viewed:.2} | {:.0} | {laid_out:.2} | {:.0} | {:.2}× |",
            gflops(viewed),
            gflops(laid_out),
            viewed / laid_out
        );
    }
}
