//! f32 matrix products for the denoiser at inference: `C = A · B (+ bias)`
//! with `B` packed once ([`PackedMatrix`]).
//!
//! Why our own kernel: at the shapes the denoiser runs (121–968 rows,
//! 256–3072 wide) the `gemm` crate reaches ~22 GFLOP/s per core here, a
//! fifth of what the AVX-512 units give (PyTorch's MKL: ~120 GFLOP/s per
//! core), and the denoiser forward is almost all matrix products. The
//! weights never change during sampling, so they are packed once, at bundle
//! load, into 32-column panels (`k × 32`, zero-padded); `A` is copied per
//! call into 12-row panels (`k × 12`), and a 12 × 32 register-blocked
//! AVX-512 micro-kernel streams both: per `k`, two 16-lane loads of `B`,
//! twelve broadcasts of `A` from one sequential stream, 24 FMAs. A ragged
//! last panel runs a kernel with exactly its row count. `K` is cut into
//! blocks of 256, so a block of a `B` panel (32 KB) stays in L1 while the
//! tile's row panels stream past it. Tiles of 48 rows × 128 columns (or
//! × 32 when a product has few tiles, so two threads finish together) are
//! spread over the rayon pool. `B` lives on 64-byte boundaries: 64-byte
//! loads that straddle two cache lines cost about a fifth of the speed.
//!
//! CPUs without AVX-512 (checked at run time; the binary is built for
//! baseline x86-64) and other architectures get the `gemm` crate on a plain
//! row-major copy: the same results to rounding.

use rayon::prelude::*;

/// Columns per packed panel (two 16-lane vectors).
const NR: usize = 32;
/// Rows per micro-kernel call.
const MR: usize = 12;
/// Rows per parallel tile (4 micro-kernel calls).
const MC: usize = 4 * MR;
/// Panels per parallel tile (128 columns).
const NC: usize = 4;
/// A of at least this many values is packed on the rayon pool.
const PARALLEL_PACK: usize = 1 << 18;
/// Inner-dimension block: a 32-column panel block of B is KC × 128 bytes.
const KC: usize = 256;
/// Below this many multiply-adds a product runs on the calling thread.
const PARALLEL_MACS: usize = 1 << 21;

/// `B` of `C = A · B`: a `k × n` matrix in the layout the kernel wants,
/// with an optional bias row added to every row of `C`.
#[derive(Debug, Clone)]
pub struct PackedMatrix {
    k: usize,
    n: usize,
    /// AVX-512: `ceil(n / 32)` panels of `k × 32`; otherwise row-major `k × n`.
    data: AlignedValues,
    /// `n` values, zero-padded to a whole panel.
    bias: Option<Vec<f32>>,
    simd: bool,
}

impl PackedMatrix {
    /// Packs the `k × n` matrix whose element `(row, col)` is
    /// `b[row * row_stride + col * col_stride]`.
    ///
    /// # Panics
    /// If `b` is too short for the strides (a programming error: callers
    /// pass tensors of known shape).
    pub fn new(b: &[f32], k: usize, n: usize, row_stride: usize, col_stride: usize) -> Self {
        Self::with_kernel(b, k, n, row_stride, col_stride, avx512())
    }

    /// [`Self::new`] for the AVX-512 kernel (`simd`, only if the CPU has
    /// it) or the portable `gemm` path.
    fn with_kernel(
        b: &[f32],
        k: usize,
        n: usize,
        row_stride: usize,
        col_stride: usize,
        simd: bool,
    ) -> Self {
        let at = |row: usize, col: usize| b[row * row_stride + col * col_stride];
        let data = if simd {
            let panels = n.div_ceil(NR);
            let mut data = AlignedValues::zeros(panels * k * NR);
            for (p, panel) in data.as_mut_slice().chunks_mut(k * NR).enumerate() {
                let cols = (n - p * NR).min(NR);
                let col0 = p * NR;
                if col_stride == 1 {
                    // Rows of B are contiguous: copy 32-value runs.
                    for (row, dst) in panel.chunks_mut(NR).enumerate() {
                        let src = &b[row * row_stride + col0..row * row_stride + col0 + cols];
                        dst[..cols].copy_from_slice(src);
                    }
                } else {
                    // Columns are contiguous (a transposed operand, such as
                    // the keys of attention): read each column in order.
                    for c in 0..cols {
                        for row in 0..k {
                            panel[row * NR + c] = at(row, col0 + c);
                        }
                    }
                }
            }
            data
        } else {
            let mut data = AlignedValues::zeros(k * n);
            for (i, v) in data.as_mut_slice().iter_mut().enumerate() {
                *v = at(i / n, i % n);
            }
            data
        };
        Self {
            k,
            n,
            data,
            bias: None,
            simd,
        }
    }

    /// Packs a row-major `k × n` matrix (burn's `Linear` weight layout,
    /// `[d_input, d_output]`).
    pub fn row_major(b: &[f32], k: usize, n: usize) -> Self {
        Self::new(b, k, n, n, 1)
    }

    /// Adds a bias row (`n` values) to every product.
    ///
    /// # Panics
    /// If `bias` does not have `n` values.
    pub fn with_bias(mut self, bias: &[f32]) -> Self {
        assert_eq!(bias.len(), self.n, "bias width");
        let mut padded = bias.to_vec();
        padded.resize(self.n.div_ceil(NR) * NR, 0.0);
        self.bias = Some(padded);
        self
    }

    /// Rows of `B` (the inner dimension).
    pub fn k(&self) -> usize {
        self.k
    }

    /// Columns of `B` and of the product.
    pub fn n(&self) -> usize {
        self.n
    }
}

/// 16 f32 on a 64-byte boundary: one cache line, one AVX-512 vector.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
struct Line([f32; 16]);

/// f32 values that start on a cache line (and stay there when cloned).
/// Unaligned 64-byte loads that straddle two lines cost the kernel about
/// a fifth of its speed; `Vec<f32>` gives only 16-byte alignment.
#[derive(Debug, Clone)]
struct AlignedValues {
    lines: Vec<Line>,
    len: usize,
}

impl AlignedValues {
    fn zeros(len: usize) -> Self {
        Self {
            lines: vec![Line([0.0; 16]); len.div_ceil(16)],
            len,
        }
    }

    fn as_slice(&self) -> &[f32] {
        // SAFETY: `Line` is `repr(C)` around `[f32; 16]`, so the lines are
        // `16 × lines.len() ≥ len` contiguous, initialised f32.
        unsafe { std::slice::from_raw_parts(self.lines.as_ptr().cast::<f32>(), self.len) }
    }

    fn as_mut_slice(&mut self) -> &mut [f32] {
        // SAFETY: as in `as_slice`, and `&mut self` makes the borrow unique.
        unsafe { std::slice::from_raw_parts_mut(self.lines.as_mut_ptr().cast::<f32>(), self.len) }
    }
}

/// Whether the AVX-512 kernel runs on this CPU (and `OMOMO_MATMUL` is not
/// `portable`, which forces the `gemm` crate path, e.g. to compare).
pub fn avx512() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        static DETECTED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        *DETECTED.get_or_init(|| {
            std::arch::is_x86_feature_detected!("avx512f")
                && std::env::var("OMOMO_MATMUL").as_deref() != Ok("portable")
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// `C[m × n] = A[m × k] · B (+ bias)`; `A` row-major with row stride `lda`,
/// `C` row-major with row stride `ldc` (columns past `n` are untouched).
/// `parallel: false` keeps the work on the calling thread (for callers that
/// already run in parallel).
///
/// # Panics
/// If a slice is too short for `m`, the strides and `b`'s shape.
pub fn matmul(
    a: &[f32],
    m: usize,
    lda: usize,
    b: &PackedMatrix,
    c: &mut [f32],
    ldc: usize,
    parallel: bool,
) {
    let (k, n) = (b.k, b.n);
    if m == 0 || n == 0 {
        return;
    }
    assert!(a.len() >= (m - 1) * lda + k, "A too short");
    assert!(c.len() >= (m - 1) * ldc + n, "C too short");
    assert!(lda >= k && ldc >= n, "strides");
    let parallel = parallel && m * n * k >= PARALLEL_MACS && rayon::current_num_threads() > 1;
    if !b.simd {
        return fallback(a, m, lda, b, c, ldc, parallel);
    }
    #[cfg(target_arch = "x86_64")]
    {
        let panels = n.div_ceil(NR);
        // Narrower tiles when there are few: with 2 threads, 12 tiles of
        // unequal height (121 rows = 48 + 48 + 25) leave one thread idle
        // for up to a tenth of the product; one-panel tiles balance.
        let nc = if m.div_ceil(MC) * panels.div_ceil(NC) < 32 {
            1
        } else {
            NC
        };
        let (row_tiles, col_tiles) = (m.div_ceil(MC), panels.div_ceil(nc));
        // A in 12-row panels, `k × 12` each: the kernel then broadcasts from
        // one sequential stream instead of 12 rows. The buffer is reused
        // across calls on this thread; rows past `m` in the last panel are
        // never read (the kernel runs exactly `mr` rows).
        let row_panels = m.div_ceil(MR);
        let mut scratch = A_PANELS.with(|cell| cell.take());
        if scratch.len() < row_panels * k * MR {
            scratch.resize(row_panels * k * MR, 0.0);
        }
        let pack = |(rp, dst): (usize, &mut [f32])| {
            for r in 0..(m - rp * MR).min(MR) {
                let row = &a[(rp * MR + r) * lda..(rp * MR + r) * lda + k];
                for (kk, v) in row.iter().enumerate() {
                    dst[kk * MR + r] = *v;
                }
            }
        };
        let panels_of_a = &mut scratch[..row_panels * k * MR];
        // Packing is a copy: worth a fork-join only when A is large.
        if parallel && m * k >= PARALLEL_PACK {
            panels_of_a
                .par_chunks_mut(k * MR)
                .enumerate()
                .for_each(pack);
        } else {
            panels_of_a.chunks_mut(k * MR).enumerate().for_each(pack);
        }
        let a_packed = &scratch[..row_panels * k * MR];
        let out = SharedOut(c.as_mut_ptr());
        let tile = |t: usize| {
            let (rt, ct) = (t / col_tiles, t % col_tiles);
            let rows = rt * MC..((rt + 1) * MC).min(m);
            let panel_range = ct * nc..((ct + 1) * nc).min(panels);
            // K in blocks of KC: one block of a B panel (KC × 32, 32 KB)
            // stays in L1 while the tile's row panels stream past it; later
            // blocks add to what the earlier ones wrote.
            for k0 in (0..k).step_by(KC) {
                let kc = (k - k0).min(KC);
                for p in panel_range.clone() {
                    let cols = (n - p * NR).min(NR);
                    let panel =
                        &b.data.as_slice()[p * k * NR + k0 * NR..p * k * NR + (k0 + kc) * NR];
                    let start = if k0 == 0 {
                        avx512_kernel::Start::Bias(
                            b.bias.as_ref().map(|v| &v[p * NR..(p + 1) * NR]),
                        )
                    } else {
                        avx512_kernel::Start::Accumulate
                    };
                    let mut r = rows.start;
                    while r < rows.end {
                        let mr = (rows.end - r).min(MR);
                        let base = (r / MR) * k * MR;
                        let a_panel = &a_packed[base + k0 * MR..base + (k0 + kc) * MR];
                        // SAFETY: AVX-512 was detected when `b` was packed
                        // (`b.simd`); `a_panel` holds kc × 12 values, `panel`
                        // kc × 32; the asserts above bound C's rows r..r+mr
                        // and columns p·32..p·32+cols; tiles write disjoint
                        // blocks, and a tile runs its k blocks in order.
                        unsafe {
                            avx512_kernel::block(
                                mr,
                                kc,
                                a_panel.as_ptr(),
                                panel.as_ptr(),
                                start,
                                out.at(r * ldc + p * NR),
                                ldc,
                                cols,
                            );
                        }
                        r += mr;
                    }
                }
            }
        };
        if parallel {
            (0..row_tiles * col_tiles).into_par_iter().for_each(tile);
        } else {
            (0..row_tiles * col_tiles).for_each(tile);
        }
        A_PANELS.with(|cell| cell.set(scratch));
    }
}

thread_local! {
    /// Packed-A buffer of the last product on this thread (taken while a
    /// product runs, so a nested call would just allocate its own).
    static A_PANELS: std::cell::Cell<Vec<f32>> = const { std::cell::Cell::new(Vec::new()) };
}

/// A raw pointer into C that tiles share; each tile writes its own block.
#[derive(Clone, Copy)]
struct SharedOut(*mut f32);
// SAFETY: tiles write disjoint blocks of one buffer that outlives the
// parallel loop.
unsafe impl Send for SharedOut {}
unsafe impl Sync for SharedOut {}

impl SharedOut {
    fn at(self, offset: usize) -> *mut f32 {
        // SAFETY: callers stay inside C (asserted in `matmul`).
        unsafe { self.0.add(offset) }
    }
}

fn fallback(
    a: &[f32],
    m: usize,
    lda: usize,
    b: &PackedMatrix,
    c: &mut [f32],
    ldc: usize,
    parallel: bool,
) {
    let (k, n) = (b.k, b.n);
    // SAFETY: the asserts in `matmul` bound A and C; B is row-major k × n.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            ldc as isize,
            false,
            a.as_ptr(),
            1,
            lda as isize,
            b.data.as_slice().as_ptr(),
            1,
            n as isize,
            0.0f32,
            1.0f32,
            false,
            false,
            false,
            if parallel {
                gemm::Parallelism::Rayon(0)
            } else {
                gemm::Parallelism::None
            },
        );
    }
    if let Some(bias) = &b.bias {
        for row in 0..m {
            for (out, add) in c[row * ldc..row * ldc + n].iter_mut().zip(bias) {
                *out += add;
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512_kernel {
    use std::arch::x86_64::*;

    use super::{MR, NR};

    /// How a block's accumulators start.
    #[derive(Clone, Copy)]
    pub(super) enum Start<'a> {
        /// From the bias row (32 values) or zero: the first k block.
        Bias(Option<&'a [f32]>),
        /// From what C holds: a later k block.
        Accumulate,
    }

    /// Rows `0..mr` (≤ 12) of a 32-column panel from a packed 12-row panel
    /// of A (`a[kk * 12 + r]`), over `k` steps. Dispatches to a kernel with
    /// exactly `mr` accumulator rows, so a ragged last panel (121 = 10 × 12
    /// + 1 rows at B = 1) does not pay for twelve.
    ///
    /// # Safety
    /// AVX-512F must be available; `a` must hold `k × 12` values, `panel`
    /// `k × 32` values, `c` `mr` rows of `cols` values at stride `ldc`.
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn block(
        mr: usize,
        k: usize,
        a: *const f32,
        panel: *const f32,
        start: Start<'_>,
        c: *mut f32,
        ldc: usize,
        cols: usize,
    ) {
        macro_rules! rows {
            ($($r:literal)*) => {
                match mr {
                    // SAFETY: forwarded from the caller.
                    $($r => unsafe { rows::<$r>(k, a, panel, start, c, ldc, cols) },)*
                    _ => unreachable!("at most {MR} rows per block"),
                }
            };
        }
        rows!(1 2 3 4 5 6 7 8 9 10 11 12)
    }

    /// [`block`] with `R` accumulator rows.
    #[target_feature(enable = "avx512f")]
    unsafe fn rows<const R: usize>(
        k: usize,
        a: *const f32,
        panel: *const f32,
        start: Start<'_>,
        c: *mut f32,
        ldc: usize,
        cols: usize,
    ) {
        // SAFETY: the caller guarantees the extents. Wrapping pointer
        // arithmetic keeps debug-build checks out of the inner loop, so the
        // accumulators stay in registers.
        unsafe {
            let lanes = |n: usize| -> __mmask16 {
                if n >= 16 {
                    0xFFFF
                } else {
                    ((1u32 << n) - 1) as __mmask16
                }
            };
            let (m0, m1) = (lanes(cols), lanes(cols.saturating_sub(16)));
            let mut acc = [[_mm512_setzero_ps(); 2]; R];
            match start {
                Start::Bias(Some(b)) => {
                    let init = [
                        _mm512_loadu_ps(b.as_ptr()),
                        _mm512_loadu_ps(b.as_ptr().add(16)),
                    ];
                    acc = [init; R];
                }
                Start::Bias(None) => {}
                Start::Accumulate => {
                    for (r, row) in acc.iter_mut().enumerate() {
                        let src = c.wrapping_add(r * ldc);
                        row[0] = _mm512_maskz_loadu_ps(m0, src);
                        row[1] = _mm512_maskz_loadu_ps(m1, src.wrapping_add(16));
                    }
                }
            }
            let (mut a_ptr, mut b_ptr) = (a, panel);
            for _ in 0..k {
                let b0 = _mm512_loadu_ps(b_ptr);
                let b1 = _mm512_loadu_ps(b_ptr.wrapping_add(16));
                for (r, row) in acc.iter_mut().enumerate() {
                    let av = _mm512_set1_ps(*a_ptr.wrapping_add(r));
                    row[0] = _mm512_fmadd_ps(av, b0, row[0]);
                    row[1] = _mm512_fmadd_ps(av, b1, row[1]);
                }
                a_ptr = a_ptr.wrapping_add(MR);
                b_ptr = b_ptr.wrapping_add(NR);
            }
            for (r, row) in acc.iter().enumerate() {
                let dst = c.wrapping_add(r * ldc);
                if cols == NR {
                    _mm512_storeu_ps(dst, row[0]);
                    _mm512_storeu_ps(dst.wrapping_add(16), row[1]);
                } else {
                    _mm512_mask_storeu_ps(dst, m0, row[0]);
                    _mm512_mask_storeu_ps(dst.wrapping_add(16), m1, row[1]);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reference(a: &[f32], m: usize, k: usize, b: &[f32], n: usize, bias: &[f32]) -> Vec<f32> {
        let mut c = vec![0f32; m * n];
        for i in 0..m {
            for j in 0..n {
                let mut s = bias[j] as f64;
                for kk in 0..k {
                    s += a[i * k + kk] as f64 * b[kk * n + j] as f64;
                }
                c[i * n + j] = s as f32;
            }
        }
        c
    }

    fn values(len: usize, seed: u32) -> Vec<f32> {
        let mut x = seed.wrapping_mul(2_654_435_761).max(1);
        (0..len)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                (x % 2001) as f32 / 1000.0 - 1.0
            })
            .collect()
    }

    #[test]
    fn products_match_a_plain_triple_loop_at_ragged_shapes() {
        for &(m, k, n) in &[
            (1, 1, 1),
            (13, 7, 33),
            (121, 64, 204),
            (25, 300, 6),
            (121, 512, 1024),
            (50, 33, 31),
            // Enough tiles for the 128-column ones; k spans three K blocks.
            (200, 600, 1100),
        ] {
            let (a, b, bias) = (values(m * k, 1), values(k * n, 2), values(n, 3));
            let want = reference(&a, m, k, &b, n, &bias);
            for (parallel, simd) in [(false, true), (true, true), (false, false), (true, false)] {
                let packed =
                    PackedMatrix::with_kernel(&b, k, n, n, 1, simd && avx512()).with_bias(&bias);
                let mut got = vec![f32::NAN; m * n];
                matmul(&a, m, k, &packed, &mut got, n, parallel);
                let worst = got
                    .iter()
                    .zip(&want)
                    .map(|(g, w)| (g - w).abs())
                    .fold(0f32, f32::max);
                assert!(worst < 1e-4 * k as f32, "{m}x{k}x{n}: {worst}");
            }
        }
    }

    #[test]
    fn strided_operands_and_output_columns_outside_n_are_left_alone() {
        let (m, k, n) = (14, 20, 40);
        // A with row stride 25, B given transposed (column stride k).
        let a_wide = values(m * 25, 4);
        let a: Vec<f32> = (0..m)
            .flat_map(|i| a_wide[i * 25..i * 25 + k].to_vec())
            .collect();
        let b = values(k * n, 5);
        let b_t: Vec<f32> = (0..n)
            .flat_map(|j| (0..k).map(move |kk| (j, kk)))
            .map(|(j, kk)| b[kk * n + j])
            .collect();
        let want = reference(&a, m, k, &b, n, &vec![0.0; n]);
        for simd in [true, false] {
            let packed = PackedMatrix::with_kernel(&b_t, k, n, 1, k, simd && avx512());
            let ldc = n + 3;
            let mut got = vec![7.0f32; m * ldc];
            matmul(&a_wide, m, 25, &packed, &mut got, ldc, true);
            for i in 0..m {
                for j in 0..n {
                    assert!((got[i * ldc + j] - want[i * n + j]).abs() < 1e-4);
                }
                assert_eq!(&got[i * ldc + n..(i + 1) * ldc], &[7.0; 3]);
            }
        }
    }
}
