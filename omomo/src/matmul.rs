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
//! twelve broadcasts of `A` from one sequential stream, 24 FMAs. Tiles of 48 rows × 128
//! columns are spread over the rayon pool.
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
/// Below this many multiply-adds a product runs on the calling thread.
const PARALLEL_MACS: usize = 1 << 21;

/// `B` of `C = A · B`: a `k × n` matrix in the layout the kernel wants,
/// with an optional bias row added to every row of `C`.
#[derive(Debug, Clone)]
pub struct PackedMatrix {
    k: usize,
    n: usize,
    /// AVX-512: `ceil(n / 32)` panels of `k × 32`; otherwise row-major `k × n`.
    data: Vec<f32>,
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
            let mut data = vec![0f32; panels * k * NR];
            for p in 0..panels {
                let cols = (n - p * NR).min(NR);
                let panel = &mut data[p * k * NR..(p + 1) * k * NR];
                for row in 0..k {
                    for c in 0..cols {
                        panel[row * NR + c] = at(row, p * NR + c);
                    }
                }
            }
            data
        } else {
            (0..k)
                .flat_map(|row| (0..n).map(move |col| (row, col)))
                .map(|(row, col)| at(row, col))
                .collect()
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
        let (row_tiles, col_tiles) = (m.div_ceil(MC), panels.div_ceil(NC));
        // A in 12-row panels, `k × 12` each (zero rows past m): the kernel
        // then broadcasts from one sequential stream instead of 12 rows.
        let row_panels = m.div_ceil(MR);
        let mut a_packed = vec![0f32; row_panels * k * MR];
        for (rp, dst) in a_packed.chunks_mut(k * MR).enumerate() {
            for r in 0..(m - rp * MR).min(MR) {
                let row = &a[(rp * MR + r) * lda..(rp * MR + r) * lda + k];
                for (kk, v) in row.iter().enumerate() {
                    dst[kk * MR + r] = *v;
                }
            }
        }
        let a_packed = &a_packed;
        let out = SharedOut(c.as_mut_ptr());
        let tile = |t: usize| {
            let (rt, ct) = (t / col_tiles, t % col_tiles);
            let rows = rt * MC..((rt + 1) * MC).min(m);
            let panel_range = ct * NC..((ct + 1) * NC).min(panels);
            for p in panel_range {
                let cols = (n - p * NR).min(NR);
                let panel = &b.data[p * k * NR..(p + 1) * k * NR];
                let bias = b.bias.as_ref().map(|v| &v[p * NR..(p + 1) * NR]);
                let mut r = rows.start;
                while r < rows.end {
                    let mr = (rows.end - r).min(MR);
                    let a_panel = &a_packed[(r / MR) * k * MR..(r / MR + 1) * k * MR];
                    // SAFETY: AVX-512 was detected when `b` was packed
                    // (`b.simd`); `a_panel` holds k × 12 values, `panel`
                    // k × 32; the asserts above bound C's rows r..r+mr and
                    // columns p·32..p·32+cols; tiles write disjoint blocks.
                    unsafe {
                        avx512_kernel::block(
                            mr,
                            k,
                            a_panel.as_ptr(),
                            panel.as_ptr(),
                            bias,
                            out.at(r * ldc + p * NR),
                            ldc,
                            cols,
                        );
                    }
                    r += mr;
                }
            }
        };
        if parallel {
            (0..row_tiles * col_tiles).into_par_iter().for_each(tile);
        } else {
            (0..row_tiles * col_tiles).for_each(tile);
        }
    }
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
            b.data.as_ptr(),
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

    /// Rows `0..mr` (≤ 12) of a 32-column panel from a packed 12-row panel
    /// of A (`a[kk * 12 + r]`).
    ///
    /// # Safety
    /// AVX-512F must be available; `a` must hold `k × 12` values, `panel`
    /// `k × 32` values, `c` `mr` rows of `cols` values at stride `ldc`.
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn block(
        mr: usize,
        k: usize,
        a: *const f32,
        panel: *const f32,
        bias: Option<&[f32]>,
        c: *mut f32,
        ldc: usize,
        cols: usize,
    ) {
        // SAFETY: the caller guarantees the extents. Wrapping pointer
        // arithmetic keeps debug-build checks out of the inner loop, so the
        // 24 accumulators stay in registers.
        unsafe {
            let init = match bias {
                Some(b) => [
                    _mm512_loadu_ps(b.as_ptr()),
                    _mm512_loadu_ps(b.as_ptr().add(16)),
                ],
                None => [_mm512_setzero_ps(); 2],
            };
            let mut acc = [init; MR];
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
            let lanes = |n: usize| -> __mmask16 {
                if n >= 16 {
                    0xFFFF
                } else {
                    ((1u32 << n) - 1) as __mmask16
                }
            };
            let (m0, m1) = (lanes(cols), lanes(cols.saturating_sub(16)));
            for (r, row) in acc.iter().enumerate().take(mr) {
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
