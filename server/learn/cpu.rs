//! The CPU kernels the fused ops share: a single-threaded GEMM on row-major slices, and a
//! view of a tensor's contiguous f32 storage.

use candle_core::{CpuStorage, Layout, Result, bail};

pub fn sigmoid(v: f32) -> f32 {
    1.0 / (1.0 + (-v).exp())
}

/// `dst (m×n) = [dst +] a (m×k) · b (k×n)` on row-major slices; `a_t` / `b_t` read `a` as
/// stored k×m / `b` as stored n×k (their transposes), and `dst_row` is the distance between
/// rows of `dst` (n for a dense matrix).
#[allow(clippy::too_many_arguments)]
pub fn gemm(
    dst: &mut [f32],
    dst_row: usize,
    a: &[f32],
    a_t: bool,
    b: &[f32],
    b_t: bool,
    (m, k, n): (usize, usize, usize),
    accumulate: bool,
) {
    assert!(a.len() >= m * k && b.len() >= k * n);
    assert!(m == 0 || dst.len() >= (m - 1) * dst_row + n);
    let (a_cs, a_rs) = if a_t { (m, 1) } else { (1, k) };
    let (b_cs, b_rs) = if b_t { (k, 1) } else { (1, n) };
    // SAFETY: the asserts above keep every index the strides reach inside the slices, and
    // `dst` does not alias `a` or `b` (it is borrowed mutably).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            dst_row as isize,
            accumulate,
            a.as_ptr(),
            a_cs as isize,
            a_rs as isize,
            b.as_ptr(),
            b_cs as isize,
            b_rs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            // One thread: training runs beside the web server on a shared machine.
            gemm::Parallelism::None,
        );
    }
}

pub fn contiguous<'a>(s: &'a CpuStorage, l: &Layout) -> Result<&'a [f32]> {
    let CpuStorage::F32(data) = s else {
        bail!("the fused ops run on f32")
    };
    match l.contiguous_offsets() {
        Some((from, to)) => Ok(&data[from..to]),
        None => bail!("the fused ops need contiguous inputs"),
    }
}

/// The fused ops' gradient check.
#[cfg(test)]
pub mod check {
    use candle_core::{Device, Tensor, Var};

    /// Compares two sets of gradients (per named input, flattened), relative to the largest
    /// of the reference's.
    pub fn same_gradients(names: &[&str], fused: &[Vec<f32>], reference: &[Vec<f32>]) {
        for (name, (a, b)) in names.iter().zip(fused.iter().zip(reference)) {
            assert_eq!(a.len(), b.len());
            let scale = b.iter().fold(0f32, |m, v| m.max(v.abs())).max(1.0);
            for (k, (p, q)) in a.iter().zip(b).enumerate() {
                assert!((p - q).abs() < 1e-4 * scale, "d{name}[{k}]: {p} vs {q}");
            }
        }
    }

    /// Compares `grads` (per var, flattened) with central finite differences of `loss` at a
    /// spread of coordinates of every var, first and last included.
    pub fn finite_differences(vars: &[&Var], grads: &[Vec<f32>], loss: impl Fn() -> f32) {
        let eps = 1e-2f32;
        for (which, var) in vars.iter().enumerate() {
            let base: Vec<f32> = var.as_tensor().flatten_all().unwrap().to_vec1().unwrap();
            let set = |v: Vec<f32>| {
                var.set(&Tensor::from_vec(v, var.shape(), &Device::Cpu).unwrap())
                    .unwrap()
            };
            for k in [0, base.len() / 3, base.len() / 2, base.len() - 1] {
                let at = |delta: f32| {
                    let mut v = base.clone();
                    v[k] += delta;
                    set(v);
                    loss()
                };
                let numeric = (at(eps) - at(-eps)) / (2.0 * eps);
                set(base.clone());
                let analytic = grads[which][k];
                assert!(
                    (numeric - analytic).abs() < 2e-3 + 2e-2 * analytic.abs(),
                    "input {which}[{k}]: finite difference {numeric}, backward {analytic}"
                );
            }
        }
    }
}
