//! The CPU kernels the fused ops share: a single-threaded GEMM on row-major slices, a view
//! of a tensor's contiguous f32 storage, and how many threads a fused op may split its batch
//! over now.

use std::sync::atomic::{AtomicUsize, Ordering};

use candle_core::{CpuStorage, Layout, Result, bail};

/// Training runs now (each a [`Training`] guard).
static TRAINING: AtomicUsize = AtomicUsize::new(0);
/// The cores training may use in all (0: the machine's).
static CORES: AtomicUsize = AtomicUsize::new(0);

/// Held by the thread a network trains on: a training alone takes the idle cores, and gives
/// them back as soon as another one starts (each fused op asks [`threads`] when it runs).
/// The training has threads of its own for its ops' parts, so that on a machine where two
/// trainings each get several cores, a thread of one never waits inside the other's op.
pub struct Training {
    _threads: Threads,
}

impl Training {
    pub fn start() -> Training {
        TRAINING.fetch_add(1, Ordering::SeqCst);
        Training {
            _threads: Threads::start(),
        }
    }
}

impl Drop for Training {
    fn drop(&mut self) {
        if TRAINING.fetch_sub(1, Ordering::SeqCst) == 1 {
            // The last training gives back what the allocator kept for its steps
            // ([`keep_freed_memory`]), so an idle server shrinks again.
            #[cfg(all(target_os = "linux", target_env = "gnu"))]
            // SAFETY: malloc_trim only returns free memory to the kernel; it is thread-safe.
            unsafe {
                libc::malloc_trim(0);
            }
        }
    }
}

thread_local! {
    /// The threads of the training on this thread, while there is one.
    static OWN_POOL: std::cell::RefCell<Option<std::sync::Arc<rayon::ThreadPool>>> =
        const { std::cell::RefCell::new(None) };
    /// Whether this thread runs a part handed out by [`each`]: its ops then stay on it.
    static IN_PART: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// A pool of threads for the ops run on this thread, while held; the one before it comes
/// back when it is dropped. Not `Send`: it must be dropped on the thread it was started on.
struct Threads {
    before: Option<std::sync::Arc<rayon::ThreadPool>>,
    _here: std::marker::PhantomData<*const ()>,
}

impl Threads {
    fn start() -> Threads {
        let pool = std::sync::Arc::new(new_pool());
        Threads {
            before: OWN_POOL.with(|own| own.borrow_mut().replace(pool)),
            _here: std::marker::PhantomData,
        }
    }
}

impl Drop for Threads {
    fn drop(&mut self) {
        let before = self.before.take();
        OWN_POOL.with(|own| *own.borrow_mut() = before);
    }
}

/// Makes the allocator keep the memory a training step frees for the next step; the
/// binaries call it first thing, before any other thread starts. glibc by default hands
/// large blocks back to the kernel (unmapping them, trimming a heap's free top) and maps them
/// afresh in the next step; two threads faulting pages in at once queue on the process's
/// lock of its memory map, so a step split over two threads gained 1.5× where it gains 1.9×
/// with the memory kept (benches/README.md). Blocks under 32 MiB now come from the heaps,
/// and up to 1 GiB free at a heap's top stays mapped while trainings run; the last one to
/// end gives it back ([`Training`]'s drop). Elsewhere than glibc it does nothing.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt sets two of the allocator's thresholds. glibc reads them without a
    // lock, so it is called before other threads exist (the binaries' first line).
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30);
    }
}

/// Limits the cores training uses in all (0: every core of the machine); the benchmark
/// measures one thread against two with it.
pub fn set_cores(n: usize) {
    CORES.store(n, Ordering::SeqCst);
}

/// How many threads a fused op may use now: the cores shared among the trainings running
/// (at least one each; outside a training, as one training), and one inside a part that
/// [`each`] handed out, whose siblings hold the other threads.
pub fn threads() -> usize {
    if IN_PART.get() {
        return 1;
    }
    let cores = match CORES.load(Ordering::SeqCst) {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    };
    share(cores, TRAINING.load(Ordering::SeqCst))
}

/// Each of `trainings` trainings' share of `cores`.
fn share(cores: usize, trainings: usize) -> usize {
    (cores / trainings.max(1)).max(1)
}

/// The ranges a fused op hands its threads: `rows` batch rows in at most [`threads`]
/// contiguous parts of at least `min` rows.
pub fn parts(rows: usize, min: usize) -> Vec<std::ops::Range<usize>> {
    split(rows, min, threads())
}

/// `rows` in at most `threads` even contiguous ranges of at least `min` rows (one, whole, when
/// there are fewer).
pub(super) fn split(rows: usize, min: usize, threads: usize) -> Vec<std::ops::Range<usize>> {
    let n = threads.min(rows / min.max(1)).max(1);
    (0..n).map(|k| rows * k / n..rows * (k + 1) / n).collect()
}

/// Runs `work` on each item on a thread of its own and answers the results in order. The
/// threads are the training's (or, outside one, a shared pool's), started once: a thread started per op (four per step)
/// cost more than the op's half of the work once the ops were fast, not least because each
/// new thread builds the GEMM's packing buffers afresh.
pub fn each<I: Send, T: Send>(items: Vec<I>, work: impl Fn(I) -> T + Sync) -> Vec<T> {
    use rayon::prelude::*;
    // Inside a part the other threads hold their own parts: a nested call runs in place.
    if items.len() <= 1 || IN_PART.get() {
        return items.into_iter().map(work).collect();
    }
    let part = |item| {
        let _inside = Inside::enter();
        work(item)
    };
    let part = &part;
    let run = |pool: &rayon::ThreadPool| pool.install(|| items.into_par_iter().map(part).collect());
    match OWN_POOL.with(|own| own.borrow().clone()) {
        Some(own) => run(&own),
        None => run(shared_pool()),
    }
}

/// Marks the thread as running a part of [`each`] while held, also through a panic.
struct Inside(bool);

impl Inside {
    fn enter() -> Inside {
        Inside(IN_PART.replace(true))
    }
}

impl Drop for Inside {
    fn drop(&mut self) {
        IN_PART.set(self.0);
    }
}

/// The threads of ops outside a [`Training`] (the benchmark's, the tests'), started once.
fn shared_pool() -> &'static rayon::ThreadPool {
    static POOL: std::sync::OnceLock<rayon::ThreadPool> = std::sync::OnceLock::new();
    POOL.get_or_init(new_pool)
}

/// Training threads, as many as the machine has cores (a training uses [`threads`] of
/// them); separate from candle's (rayon's global pool, one thread unless
/// `RAYON_NUM_THREADS` says otherwise).
fn new_pool() -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(std::thread::available_parallelism().map_or(1, |n| n.get()))
        .thread_name(|i| format!("gazelab-train-{i}"))
        .build()
        .expect("the training threads start")
}

/// tanh to within a few float32 ulps: Eigen's rational approximation (odd degree 13 over
/// even degree 6, clamped where tanh rounds to ±1; the clamp of its build without fused
/// multiply-add, as Rust compiles this). Below about −15.8 the sigmoid built on it is exactly
/// 0: right for gates and swish, not for anything that takes its logarithm. It has no branch and no library call, so
/// a loop of it vectorises; libm's `tanhf`, called per element, was the largest part of the
/// LSTM's step (five of these per unit and time step).
#[inline(always)]
pub fn tanh(x: f32) -> f32 {
    const LIMIT: f32 = 7.905_311;
    let x = x.clamp(-LIMIT, LIMIT);
    let x2 = x * x;
    let mut p = -2.760_768_5e-16_f32;
    p = p * x2 + 2.000_188e-13;
    p = p * x2 + -8.604_672e-11;
    p = p * x2 + 5.122_297e-8;
    p = p * x2 + 1.485_722_4e-5;
    p = p * x2 + 6.372_619_3e-4;
    p = p * x2 + 4.893_524_6e-3;
    let mut q = 1.198_258_4e-6_f32;
    q = q * x2 + 1.185_347_1e-4;
    q = q * x2 + 2.268_434_7e-3;
    q = q * x2 + 4.893_525e-3;
    x * p / q
}

/// The logistic function, as `tanh` above: σ(v) = (1 + tanh(v/2)) / 2.
#[inline(always)]
pub fn sigmoid(v: f32) -> f32 {
    0.5 + 0.5 * tanh(0.5 * v)
}

/// e^x to about one float32 ulp, branch-free so that a loop of it vectorises (Cephes'
/// `expf`: x = n·ln 2 + r with |r| ≤ ln 2 / 2, e^r by a degree-7 polynomial, 2^n put into
/// the exponent bits). The softmax takes 1,800 of these per window; libm's, called per
/// element, would be a tenth of the Transformer's step. Clamped so that 2^n stays a normal
/// float32: below about −87.3 it gives about 1.2·10⁻³⁸ rather than a subnormal or 0, above
/// 127.5 · ln 2 (n = 128 would be infinity's bits) about 2.4·10³⁸.
#[inline(always)]
pub fn exp(x: f32) -> f32 {
    let x = x.clamp(-87.3, 88.376_26);
    let n = (x * std::f32::consts::LOG2_E + 0.5).floor();
    // ln 2 in two parts, so that n · ln 2 is exact in its first.
    let r = x - n * 0.693_359_4 - n * -2.121_944_4e-4;
    let mut p = 1.987_569_1e-4_f32;
    p = p * r + 1.398_199_9e-3;
    p = p * r + 8.333_452e-3;
    p = p * r + 4.166_579_6e-2;
    p = p * r + 1.666_666_5e-1;
    p = p * r + 0.5;
    let e = p * r * r + r + 1.0;
    e * f32::from_bits(((n as i32 + 127) as u32) << 23)
}

/// Applies `f` to every element, vectorised with the widest instructions the CPU has
/// (AVX2 where there is, else the baseline SSE2).
#[inline(always)]
pub fn map(xs: &mut [f32], f: impl Fn(f32) -> f32 + Copy) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        return unsafe { map_avx2(xs, f) };
    }
    xs.iter_mut().for_each(|x| *x = f(*x));
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn map_avx2(xs: &mut [f32], f: impl Fn(f32) -> f32 + Copy) {
    xs.iter_mut().for_each(|x| *x = f(*x));
}

/// `f` of every element of `a` into the pair (`a`, `b`): two results of one computation,
/// vectorised as [`map`].
#[inline(always)]
pub fn map_into(a: &mut [f32], b: &mut [f32], f: impl Fn(f32) -> (f32, f32) + Copy) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        return unsafe { map_into_avx2(a, b, f) };
    }
    a.iter_mut().zip(b).for_each(|(x, y)| (*x, *y) = f(*x));
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn map_into_avx2(a: &mut [f32], b: &mut [f32], f: impl Fn(f32) -> (f32, f32) + Copy) {
    a.iter_mut().zip(b).for_each(|(x, y)| (*x, *y) = f(*x));
}

/// `f(a, b)` of every pair into `a`, vectorised as [`map`].
#[inline(always)]
pub fn zip_map(a: &mut [f32], b: &[f32], f: impl Fn(f32, f32) -> f32 + Copy) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        return unsafe { zip_map_avx2(a, b, f) };
    }
    a.iter_mut().zip(b).for_each(|(x, &y)| *x = f(*x, y));
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn zip_map_avx2(a: &mut [f32], b: &[f32], f: impl Fn(f32, f32) -> f32 + Copy) {
    a.iter_mut().zip(b).for_each(|(x, &y)| *x = f(*x, y));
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
    let (a, b) = (View::dense(a, k, a_t, m), View::dense(b, n, b_t, k));
    gemm_view(dst, dst_row, a, b, (m, k, n), accumulate, 1.0);
}

/// The transpose of the row-major matrix `m` (`rows` × `cols`), row-major: a right-hand
/// side that many small GEMMs read is laid out once, since the GEMM reads a transposed one
/// several times slower at a few rows (benches/README.md, run G).
pub fn transpose(m: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    assert_eq!(m.len(), rows * cols);
    let mut t = vec![0f32; m.len()];
    for (r, row) in m.chunks_exact(cols).enumerate() {
        for (c, &v) in row.iter().enumerate() {
            t[c * rows + r] = v;
        }
    }
    t
}

/// The parts' gradients of a fused op as the whole batch's: their input gradients one after
/// another, and the sums of their two weight gradients (each part's as large as the whole's).
pub fn join_gradients(
    parts: Vec<(Vec<f32>, Vec<f32>, Vec<f32>)>,
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let mut parts = parts.into_iter();
    let (mut dx, mut first, mut second) = parts.next().unwrap_or_default();
    for (pdx, pfirst, psecond) in parts {
        dx.extend_from_slice(&pdx);
        add_into(&mut first, &pfirst);
        add_into(&mut second, &psecond);
    }
    (dx, first, second)
}

/// A matrix inside a slice: element (i, j) at `i · row + j · col`.
#[derive(Clone, Copy)]
pub struct View<'a> {
    pub data: &'a [f32],
    pub row: usize,
    pub col: usize,
}

impl<'a> View<'a> {
    /// A row-major matrix whose rows lie `row` apart (its width, or a wider matrix's for a
    /// block of columns).
    pub fn rows(data: &'a [f32], row: usize) -> View<'a> {
        View { data, row, col: 1 }
    }

    /// Its transpose: the same elements read column by column.
    pub fn t(self) -> View<'a> {
        View {
            row: self.col,
            col: self.row,
            ..self
        }
    }

    /// A row-major matrix `cols` wide, or (`transposed`) the transpose of one `rows` wide.
    fn dense(data: &'a [f32], cols: usize, transposed: bool, rows: usize) -> View<'a> {
        if transposed {
            View::rows(data, rows).t()
        } else {
            View::rows(data, cols)
        }
    }

    /// Whether every element of an `rows` × `cols` matrix lies in the slice.
    fn holds(&self, rows: usize, cols: usize) -> bool {
        if rows == 0 || cols == 0 {
            return true;
        }
        let last = (rows - 1)
            .checked_mul(self.row)
            .zip((cols - 1).checked_mul(self.col))
            .and_then(|(a, b)| a.checked_add(b));
        last.is_some_and(|i| i < self.data.len())
    }
}

/// `dst (m×n) = [dst +] scale · a (m×k) · b (k×n)` for matrices anywhere in their slices
/// (the attention's heads are column blocks of one wide matrix).
pub fn gemm_view(
    dst: &mut [f32],
    dst_row: usize,
    a: View,
    b: View,
    (m, k, n): (usize, usize, usize),
    accumulate: bool,
    scale: f32,
) {
    assert!(a.holds(m, k) && b.holds(k, n));
    assert!(m == 0 || dst.len() >= (m - 1) * dst_row + n);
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
            a.data.as_ptr(),
            a.col as isize,
            a.row as isize,
            b.data.as_ptr(),
            b.col as isize,
            b.row as isize,
            1.0,
            scale,
            false,
            false,
            false,
            // One thread per GEMM: the fused ops split their batch over threads instead.
            gemm::Parallelism::None,
        );
    }
}

/// Adds `bias` to every row of `m` (rows × bias.len()).
pub fn add_rows(m: &mut [f32], bias: &[f32]) {
    for row in m.chunks_exact_mut(bias.len()) {
        for (v, b) in row.iter_mut().zip(bias) {
            *v += b;
        }
    }
}

/// Adds the column sums of `m` (rows × width) to `sums`: a bias's gradient.
pub fn add_column_sums(sums: &mut [f32], m: &[f32]) {
    for row in m.chunks_exact(sums.len()) {
        for (o, v) in sums.iter_mut().zip(row) {
            *o += v;
        }
    }
}

/// Adds `b` into `a` element by element (the parts' weight gradients into their sum).
pub fn add_into(a: &mut [f32], b: &[f32]) {
    for (s, v) in a.iter_mut().zip(b) {
        *s += v;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_batch_splits_into_contiguous_parts_and_trainings_share_the_cores() {
        assert_eq!(split(20, 4, 2), [0..10, 10..20]);
        assert_eq!(split(5, 4, 2).len(), 1, "too small to split");
        assert_eq!(split(9, 2, 4), [0..2, 2..4, 4..6, 6..9]);
        assert_eq!(
            (share(2, 0), share(2, 1), share(2, 2), share(2, 3)),
            (2, 2, 1, 1)
        );
        assert_eq!(each(split(9, 2, 2), |r| r.len()), [4, 5]);
    }

    #[test]
    fn inside_a_part_an_op_runs_on_one_thread() {
        set_cores(2);
        assert_eq!(parts(100, 1).len(), 2);
        let inside = each(vec![0, 1], |_| {
            (
                threads(),
                parts(100, 1).len(),
                each(vec![0, 1], |k| k).len(),
            )
        });
        assert_eq!(inside, [(1, 1, 2), (1, 1, 2)]);
        assert_eq!(threads(), 2, "outside the parts again");
    }

    #[test]
    fn a_trainings_parts_run_on_its_own_threads() {
        // The pool alone, not a whole `Training`, which would halve the other tests' share
        // of the cores while it runs.
        use std::thread::{ThreadId, current};
        let ran = || each(vec![0, 1], |_| current().id());
        let members = |pool: &rayon::ThreadPool| pool.broadcast(|_| current().id());
        let own = || {
            OWN_POOL
                .with(|o| o.borrow().clone())
                .expect("a pool of its own")
        };
        let on = |threads: &[ThreadId]| ran().iter().all(|t| threads.contains(t));
        let shared = members(shared_pool());
        assert!(on(&shared));
        let threads = Threads::start();
        let first = members(&own());
        assert!(
            first.iter().all(|t| !shared.contains(t)),
            "threads of its own"
        );
        assert!(on(&first), "the parts run on the training's threads");
        let nested = Threads::start();
        assert!(on(&members(&own())));
        drop(nested);
        assert!(on(&first), "the outer pool is back");
        drop(threads);
        assert!(OWN_POOL.with(|o| o.borrow().is_none()));
        assert!(on(&shared));
    }

    #[test]
    fn the_activations_agree_with_the_library_functions_to_float_precision() {
        let mut worst = (0f32, 0f32);
        for k in -40_000..=40_000 {
            let x = k as f32 / 1000.0;
            let t = (tanh(x) - (x as f64).tanh() as f32).abs();
            let s = (sigmoid(x) - (1.0 / (1.0 + (-(x as f64)).exp())) as f32).abs();
            worst = (worst.0.max(t), worst.1.max(s));
        }
        // Float32's own rounding near ±1 is 6·10⁻⁸; the approximation's worst is 3·10⁻⁷.
        assert!(worst.0 < 4e-7 && worst.1 < 4e-7, "{worst:?}");
        assert_eq!((tanh(1e30), tanh(-1e30), tanh(0.0)), (1.0, -1.0, 0.0));
        let mut xs: Vec<f32> = (0..37).map(|k| k as f32 / 4.0 - 4.0).collect();
        let expected: Vec<f32> = xs.iter().map(|&x| sigmoid(x)).collect();
        map(&mut xs, sigmoid);
        assert_eq!(xs, expected, "the vectorised loop computes the same");
    }

    #[test]
    fn exp_agrees_with_the_library_function_to_float_precision() {
        let mut worst = 0f64;
        for k in -87_000..=88_370 {
            let x = k as f32 / 1000.0;
            let exact = (x as f64).exp();
            worst = worst.max((f64::from(exp(x)) - exact).abs() / exact);
        }
        // float32's own rounding is 6·10⁻⁸ of the value.
        assert!(worst < 3e-7, "relative error up to {worst:e}");
        assert_eq!(exp(0.0), 1.0);
        assert!(
            exp(-1e30) > 0.0 && exp(-1e30) < 1e-37,
            "no 0 and no NaN far below"
        );
        for x in [88.5, 88.7, 1e30] {
            assert!(exp(x).is_finite() && exp(x) > 2e38, "exp({x}) = {}", exp(x));
        }
        assert!(exp(f32::NAN).is_nan());
    }
}

/// The fused ops' gradient check.
#[cfg(test)]
pub mod check {
    use candle_core::{Device, Tensor, Var};

    /// A tensor's values, flattened.
    pub fn values(t: &Tensor) -> Vec<f32> {
        t.flatten_all().unwrap().to_vec1().unwrap()
    }

    /// The loss the checks differentiate, Σ out · r: a fixed random weighting `r` of the
    /// outputs, so the loss sees every one.
    pub fn weighted_sum(out: &Tensor, r: &Tensor) -> f32 {
        out.mul(r).unwrap().sum_all().unwrap().to_scalar().unwrap()
    }

    /// The gradient of Σ out · r for each of `vars`, flattened.
    pub fn weighted_grads(out: &Tensor, r: &Tensor, vars: &[Var]) -> Vec<Vec<f32>> {
        let grads = out.mul(r).unwrap().sum_all().unwrap().backward().unwrap();
        let of = |v: &Var| values(grads.get(v.as_tensor()).expect("a gradient for each"));
        vars.iter().map(of).collect()
    }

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
