//! f32 matrix products for the denoiser at inference: `C = A · B (+ bias)`
//! with `B` packed once ([`PackedMatrix`]).
//!
//! Why our own kernel: at the shapes the denoiser runs (121–968 rows,
//! 256–3072 wide) the `gemm` crate reaches ~22 GFLOP/s per core here, a
//! fifth of what the AVX-512 units give (PyTorch's MKL: ~120 GFLOP/s per
//! core), and the denoiser forward is almost all matrix products. The
//! weights never change during sampling, so they are packed once, at bundle
//! load, into column panels (`k × NR`, zero-padded); `A` is copied per call
//! into row panels (`k × MR`), and a register-blocked micro-kernel streams
//! both: per `k`, two vector loads of `B`, `MR` broadcasts of `A` from one
//! sequential stream, `2 · MR` FMAs. A ragged last panel runs a kernel with
//! exactly its row count. `K` is cut into blocks of 256, so a block of a `B`
//! panel stays in L1 while the tile's row panels stream past it. Tiles of
//! 48 rows × 128 columns (or × 32 when a product has few tiles, so two
//! threads finish together) are spread over the rayon pool. `B` lives on
//! 64-byte boundaries: loads that straddle two cache lines cost about a
//! fifth of the speed.
//!
//! Two micro-kernels, chosen at run time ([`kernel`]; the binary is built
//! for baseline x86-64): AVX-512F, 12 rows × 32 columns (24 of the 32 zmm
//! registers accumulate), and AVX2 + FMA, 6 rows × 16 columns (12 of the 16
//! ymm registers), for CPUs such as AMD Zen 1–3 that lack AVX-512. Other
//! CPUs and architectures get the `gemm` crate on a plain row-major copy:
//! the same results to rounding. `OMOMO_MATMUL=avx512|avx2|portable` caps
//! the choice (e.g. to run the AVX2 or the `gemm` path on an AVX-512
//! machine); [`force_kernel`] does the same from code.

use std::sync::atomic::{AtomicU8, Ordering};

use rayon::prelude::*;

/// AVX-512 register tile: rows per micro-kernel call, columns per panel
/// (two 16-lane vectors).
const MR_AVX512: usize = 12;
const NR_AVX512: usize = 32;
/// AVX2 register tile: 6 × 2 accumulators, two `B` vectors and a broadcast
/// fill 15 of the 16 ymm registers.
const MR_AVX2: usize = 6;
const NR_AVX2: usize = 16;
/// Widest panel of any kernel: bias rows are padded to a multiple of it.
const NR_MAX: usize = 32;
/// Rows per parallel tile (4 AVX-512 or 8 AVX2 micro-kernel calls).
const MC: usize = 48;
/// Columns per parallel tile.
const NC_COLUMNS: usize = 128;
/// Columns per parallel tile when a product has few tiles.
const NC_COLUMNS_FEW: usize = 32;
/// A of at least this many values is packed on the rayon pool.
const PARALLEL_PACK: usize = 1 << 18;
/// Inner-dimension block: a block of a B panel is KC × NR × 4 bytes (32 KB
/// for AVX-512, 16 KB for AVX2).
const KC: usize = 256;
/// Below this many multiply-adds a product runs on the calling thread.
const PARALLEL_MACS: usize = 1 << 21;

/// Which code computes the products.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// The AVX-512F micro-kernel (12 × 32 register tile).
    Avx512,
    /// The AVX2 + FMA micro-kernel (6 × 16 register tile).
    Avx2,
    /// The `gemm` crate on a row-major copy of `B` (any CPU).
    Portable,
}

impl Kernel {
    /// All kernels, fastest first.
    pub const ALL: [Kernel; 3] = [Kernel::Avx512, Kernel::Avx2, Kernel::Portable];

    /// The name `OMOMO_MATMUL` takes: `avx512`, `avx2` or `portable`.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Avx512 => "avx512",
            Kernel::Avx2 => "avx2",
            Kernel::Portable => "portable",
        }
    }

    /// The kernel named `name` (as [`Self::name`] writes it).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    /// Whether this CPU can run it.
    pub fn supported(self) -> bool {
        match self {
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(not(target_arch = "x86_64"))]
            Kernel::Avx512 | Kernel::Avx2 => false,
            Kernel::Portable => true,
        }
    }

    /// The kernels this CPU can run, fastest first (always ends with
    /// [`Kernel::Portable`]).
    pub fn supported_kernels() -> Vec<Kernel> {
        Self::ALL.into_iter().filter(|k| k.supported()).collect()
    }

    /// Columns per packed `B` panel; `None`: `B` is stored row-major.
    fn panel_width(self) -> Option<usize> {
        match self {
            Kernel::Avx512 => Some(NR_AVX512),
            Kernel::Avx2 => Some(NR_AVX2),
            Kernel::Portable => None,
        }
    }
}

impl std::fmt::Display for Kernel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// [`force_kernel`]'s choice: 0 none, else 1 + index in [`Kernel::ALL`].
static FORCED: AtomicU8 = AtomicU8::new(0);

/// The kernel that matrices packed from now on use: the one
/// [`force_kernel`] set, else the fastest this CPU runs, capped by
/// `OMOMO_MATMUL` (`avx512`, `avx2` or `portable`; a kernel the CPU lacks
/// falls through to the next one it has).
pub fn kernel() -> Kernel {
    match FORCED.load(Ordering::Relaxed) {
        0 => detected(),
        i => Kernel::ALL[usize::from(i) - 1],
    }
}

/// Makes every matrix packed from now on, in the whole process, use
/// `kernel` (`None`: back to [`kernel`]'s own choice); matrices packed
/// before keep theirs. For tests and benches that compare kernels in one
/// process (tests in one binary share it: force only where no other test
/// packs concurrently). Returns `false`, changing nothing, if the CPU lacks
/// `kernel`.
pub fn force_kernel(kernel: Option<Kernel>) -> bool {
    let code = match kernel {
        None => 0,
        Some(k) if !k.supported() => return false,
        Some(k) => 1 + Kernel::ALL.iter().position(|&x| x == k).expect("listed") as u8,
    };
    FORCED.store(code, Ordering::Relaxed);
    true
}

/// The detected kernel under `OMOMO_MATMUL`, decided once.
fn detected() -> Kernel {
    static DETECTED: std::sync::OnceLock<Kernel> = std::sync::OnceLock::new();
    *DETECTED.get_or_init(|| {
        let cap = match std::env::var("OMOMO_MATMUL") {
            Ok(value) => Kernel::from_name(&value).unwrap_or_else(|| {
                eprintln!(
                    "omomo: OMOMO_MATMUL={value:?} is not one of avx512, avx2, portable; ignored"
                );
                Kernel::Avx512
            }),
            Err(_) => Kernel::Avx512,
        };
        let from = Kernel::ALL.iter().position(|&k| k == cap).expect("listed");
        Kernel::ALL[from..]
            .iter()
            .copied()
            .find(|k| k.supported())
            .unwrap_or(Kernel::Portable)
    })
}

/// Whether matrices packed now use the AVX-512 kernel (see [`kernel`]).
pub fn avx512() -> bool {
    kernel() == Kernel::Avx512
}

/// `B` of `C = A · B`: a `k × n` matrix in the layout the kernel wants,
/// with an optional bias row added to every row of `C`.
#[derive(Debug, Clone)]
pub struct PackedMatrix {
    k: usize,
    n: usize,
    /// SIMD kernels: `ceil(n / NR)` panels of `k × NR` (NR their panel
    /// width); portable: row-major `k × n`.
    data: AlignedValues,
    /// `n` values, zero-padded to a multiple of [`NR_MAX`].
    bias: Option<Vec<f32>>,
    kernel: Kernel,
}

impl PackedMatrix {
    /// Packs the `k × n` matrix whose element `(row, col)` is
    /// `b[row * row_stride + col * col_stride]`, for [`kernel`]'s choice.
    ///
    /// # Panics
    /// If `b` is too short for the strides (a programming error: callers
    /// pass tensors of known shape).
    pub fn new(b: &[f32], k: usize, n: usize, row_stride: usize, col_stride: usize) -> Self {
        Self::with_kernel(b, k, n, row_stride, col_stride, kernel())
    }

    /// [`Self::new`] for a given kernel; one the CPU lacks gives
    /// [`Kernel::Portable`], so an unsupported kernel never runs.
    pub fn with_kernel(
        b: &[f32],
        k: usize,
        n: usize,
        row_stride: usize,
        col_stride: usize,
        kernel: Kernel,
    ) -> Self {
        let kernel = if kernel.supported() {
            kernel
        } else {
            Kernel::Portable
        };
        let at = |row: usize, col: usize| b[row * row_stride + col * col_stride];
        let data = if let Some(nr) = kernel.panel_width() {
            let panels = n.div_ceil(nr);
            let mut data = AlignedValues::zeros(panels * k * nr);
            for (p, panel) in data.as_mut_slice().chunks_mut(k * nr).enumerate() {
                let cols = (n - p * nr).min(nr);
                let col0 = p * nr;
                if col_stride == 1 {
                    // Rows of B are contiguous: copy NR-value runs.
                    for (row, dst) in panel.chunks_mut(nr).enumerate() {
                        let src = &b[row * row_stride + col0..row * row_stride + col0 + cols];
                        dst[..cols].copy_from_slice(src);
                    }
                } else {
                    // Columns are contiguous (a transposed operand, such as
                    // the keys of attention): read each column in order.
                    for c in 0..cols {
                        for row in 0..k {
                            panel[row * nr + c] = at(row, col0 + c);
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
            kernel,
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
        // A multiple of every panel width: kernels load whole panels.
        padded.resize(self.n.div_ceil(NR_MAX) * NR_MAX, 0.0);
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

    /// The kernel this matrix was packed for (and its products run on).
    pub fn kernel(&self) -> Kernel {
        self.kernel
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

/// `C[m × n] = A[m × k] · B (+ bias)`; `A` row-major with row stride `lda`,
/// `C` row-major with row stride `ldc` (columns past `n` are untouched).
/// `parallel: false` keeps the work on the calling thread (for callers that
/// already run in parallel). Runs on the kernel `b` was packed for.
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
    match b.kernel {
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 => panelled::<avx512_kernel::Avx512>(a, m, lda, b, c, ldc, parallel),
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2 => panelled::<avx2_kernel::Avx2>(a, m, lda, b, c, ldc, parallel),
        _ => fallback(a, m, lda, b, c, ldc, parallel),
    }
}

/// How a block's accumulators start.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
enum Start<'a> {
    /// From the bias row (NR values) or zero: the first k block.
    Bias(Option<&'a [f32]>),
    /// From what C holds: a later k block.
    Accumulate,
}

/// A register-blocked micro-kernel over packed panels.
#[cfg(target_arch = "x86_64")]
trait MicroKernel {
    /// Rows of A per call (the row-panel height).
    const MR: usize;
    /// Columns of B per panel.
    const NR: usize;

    /// Rows `0..mr` (≤ MR) of an NR-column panel from a packed MR-row
    /// panel of A (`a[kk * MR + r]`), over `k` steps, into C.
    ///
    /// # Safety
    /// The kernel's CPU features must be available; `a` must hold
    /// `k × MR` values, `panel` `k × NR` values, `c` `mr` rows of `cols`
    /// (≤ NR) values at stride `ldc`; a bias start holds NR values.
    #[allow(clippy::too_many_arguments)]
    unsafe fn block(
        mr: usize,
        k: usize,
        a: *const f32,
        panel: *const f32,
        start: Start<'_>,
        c: *mut f32,
        ldc: usize,
        cols: usize,
    );
}

/// [`matmul`] on a SIMD kernel `K`, `b` packed in `K::NR`-column panels.
#[cfg(target_arch = "x86_64")]
fn panelled<K: MicroKernel>(
    a: &[f32],
    m: usize,
    lda: usize,
    b: &PackedMatrix,
    c: &mut [f32],
    ldc: usize,
    parallel: bool,
) {
    let (k, n) = (b.k, b.n);
    let (mr_max, nr) = (K::MR, K::NR);
    let panels = n.div_ceil(nr);
    // Narrower tiles when there are few: with 2 threads, 12 tiles of
    // unequal height (121 rows = 48 + 48 + 25) leave one thread idle for up
    // to a tenth of the product; 32-column tiles balance.
    let nc = if m.div_ceil(MC) * n.div_ceil(NC_COLUMNS) < 32 {
        NC_COLUMNS_FEW / nr
    } else {
        NC_COLUMNS / nr
    };
    let (row_tiles, col_tiles) = (m.div_ceil(MC), panels.div_ceil(nc));
    // A in MR-row panels, `k × MR` each: the kernel then broadcasts from one
    // sequential stream instead of MR rows. The buffer is reused across
    // calls on this thread; rows past `m` in the last panel are never read
    // (the kernel runs exactly `mr` rows).
    let row_panels = m.div_ceil(mr_max);
    let mut scratch = A_PANELS.with(|cell| cell.take());
    if scratch.len() < row_panels * k * mr_max {
        scratch.resize(row_panels * k * mr_max, 0.0);
    }
    let pack = |(rp, dst): (usize, &mut [f32])| {
        for r in 0..(m - rp * mr_max).min(mr_max) {
            let row = &a[(rp * mr_max + r) * lda..(rp * mr_max + r) * lda + k];
            for (kk, v) in row.iter().enumerate() {
                dst[kk * mr_max + r] = *v;
            }
        }
    };
    let panels_of_a = &mut scratch[..row_panels * k * mr_max];
    // Packing is a copy: worth a fork-join only when A is large.
    if parallel && m * k >= PARALLEL_PACK {
        panels_of_a
            .par_chunks_mut(k * mr_max)
            .enumerate()
            .for_each(pack);
    } else {
        panels_of_a
            .chunks_mut(k * mr_max)
            .enumerate()
            .for_each(pack);
    }
    let a_packed = &scratch[..row_panels * k * mr_max];
    let out = SharedOut(c.as_mut_ptr());
    let tile = |t: usize| {
        let (rt, ct) = (t / col_tiles, t % col_tiles);
        let rows = rt * MC..((rt + 1) * MC).min(m);
        let panel_range = ct * nc..((ct + 1) * nc).min(panels);
        // K in blocks of KC: one block of a B panel stays in L1 while the
        // tile's row panels stream past it; later blocks add to what the
        // earlier ones wrote.
        for k0 in (0..k).step_by(KC) {
            let kc = (k - k0).min(KC);
            for p in panel_range.clone() {
                let cols = (n - p * nr).min(nr);
                let panel = &b.data.as_slice()[p * k * nr + k0 * nr..p * k * nr + (k0 + kc) * nr];
                let start = if k0 == 0 {
                    Start::Bias(b.bias.as_ref().map(|v| &v[p * nr..(p + 1) * nr]))
                } else {
                    Start::Accumulate
                };
                let mut r = rows.start;
                while r < rows.end {
                    let mr = (rows.end - r).min(mr_max);
                    let base = (r / mr_max) * k * mr_max;
                    let a_panel = &a_packed[base + k0 * mr_max..base + (k0 + kc) * mr_max];
                    // SAFETY: `b` was packed for K only if the CPU has its
                    // features (`with_kernel`); `a_panel` holds kc × MR
                    // values, `panel` kc × NR, the bias NR (padded to
                    // NR_MAX, a multiple of NR); the asserts in `matmul`
                    // bound C's rows r..r+mr and columns p·NR..p·NR+cols;
                    // tiles write disjoint blocks, and a tile runs its k
                    // blocks in order.
                    unsafe {
                        K::block(
                            mr,
                            kc,
                            a_panel.as_ptr(),
                            panel.as_ptr(),
                            start,
                            out.at(r * ldc + p * nr),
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

    use super::{MR_AVX512 as MR, MicroKernel, NR_AVX512 as NR, Start};

    /// The 12 × 32 AVX-512F kernel: per `k`, two 16-lane loads of `B`,
    /// twelve broadcasts of `A`, 24 FMAs.
    pub(super) struct Avx512;

    impl MicroKernel for Avx512 {
        const MR: usize = MR;
        const NR: usize = NR;

        /// Dispatches to a kernel with exactly `mr` accumulator rows, so a
        /// ragged last panel (121 = 10 × 12 + 1 rows at B = 1) does not pay
        /// for twelve.
        ///
        /// # Safety
        /// AVX-512F must be available; extents as [`MicroKernel::block`].
        unsafe fn block(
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
    }

    /// [`Avx512::block`] with `R` accumulator rows.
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

#[cfg(target_arch = "x86_64")]
mod avx2_kernel {
    use std::arch::x86_64::*;

    use super::{MR_AVX2 as MR, MicroKernel, NR_AVX2 as NR, Start};

    /// The 6 × 16 AVX2 + FMA kernel: per `k`, two 8-lane loads of `B`, six
    /// broadcasts of `A`, 12 FMAs; with 16 ymm registers, 12 accumulate.
    pub(super) struct Avx2;

    impl MicroKernel for Avx2 {
        const MR: usize = MR;
        const NR: usize = NR;

        /// Dispatches to a kernel with exactly `mr` accumulator rows.
        ///
        /// # Safety
        /// AVX2 and FMA must be available; extents as
        /// [`MicroKernel::block`].
        unsafe fn block(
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
            rows!(1 2 3 4 5 6)
        }
    }

    /// [`Avx2::block`] with `R` accumulator rows.
    #[target_feature(enable = "avx2,fma")]
    unsafe fn rows<const R: usize>(
        k: usize,
        a: *const f32,
        panel: *const f32,
        start: Start<'_>,
        c: *mut f32,
        ldc: usize,
        cols: usize,
    ) {
        // SAFETY: the caller guarantees the extents; masked loads and
        // stores touch only lanes below `cols` (masked-off lanes neither
        // read nor fault). Wrapping pointer arithmetic keeps debug-build
        // checks out of the inner loop, so the accumulators stay in
        // registers.
        unsafe {
            // AVX2 has no mask registers: lane i is on when its sign bit is.
            let lanes = |n: usize| -> __m256i {
                _mm256_cmpgt_epi32(
                    _mm256_set1_epi32(n.min(8) as i32),
                    _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
                )
            };
            let (m0, m1) = (lanes(cols), lanes(cols.saturating_sub(8)));
            let mut acc = [[_mm256_setzero_ps(); 2]; R];
            match start {
                Start::Bias(Some(b)) => {
                    let init = [
                        _mm256_loadu_ps(b.as_ptr()),
                        _mm256_loadu_ps(b.as_ptr().add(8)),
                    ];
                    acc = [init; R];
                }
                Start::Bias(None) => {}
                Start::Accumulate => {
                    for (r, row) in acc.iter_mut().enumerate() {
                        let src = c.wrapping_add(r * ldc);
                        row[0] = _mm256_maskload_ps(src, m0);
                        row[1] = _mm256_maskload_ps(src.wrapping_add(8), m1);
                    }
                }
            }
            let (mut a_ptr, mut b_ptr) = (a, panel);
            for _ in 0..k {
                let b0 = _mm256_loadu_ps(b_ptr);
                let b1 = _mm256_loadu_ps(b_ptr.wrapping_add(8));
                for (r, row) in acc.iter_mut().enumerate() {
                    let av = _mm256_broadcast_ss(&*a_ptr.wrapping_add(r));
                    row[0] = _mm256_fmadd_ps(av, b0, row[0]);
                    row[1] = _mm256_fmadd_ps(av, b1, row[1]);
                }
                a_ptr = a_ptr.wrapping_add(MR);
                b_ptr = b_ptr.wrapping_add(NR);
            }
            for (r, row) in acc.iter().enumerate() {
                let dst = c.wrapping_add(r * ldc);
                if cols == NR {
                    _mm256_storeu_ps(dst, row[0]);
                    _mm256_storeu_ps(dst.wrapping_add(8), row[1]);
                } else {
                    _mm256_maskstore_ps(dst, m0, row[0]);
                    _mm256_maskstore_ps(dst.wrapping_add(8), m1, row[1]);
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
    fn every_supported_kernel_matches_a_plain_triple_loop_at_ragged_shapes() {
        let kernels = Kernel::supported_kernels();
        assert_eq!(kernels.last(), Some(&Kernel::Portable));
        for &(m, k, n) in &[
            (1, 1, 1),
            (13, 7, 33),
            (121, 64, 204),
            (25, 300, 6),
            (121, 512, 1024),
            (50, 33, 31),
            // One row; one column; widths just past an 8- and a 16-lane
            // vector; rows one past an AVX2 (6) and an AVX-512 (12) panel.
            (1, 70, 300),
            (30, 40, 1),
            (7, 9, 9),
            (13, 20, 17),
            (49, 257, 8),
            // Enough tiles for the 128-column ones; k spans three K blocks.
            (200, 600, 1100),
        ] {
            let (a, b, bias) = (values(m * k, 1), values(k * n, 2), values(n, 3));
            for with_bias in [true, false] {
                let bias = if with_bias {
                    bias.clone()
                } else {
                    vec![0.0; n]
                };
                let want = reference(&a, m, k, &b, n, &bias);
                for &kernel in &kernels {
                    let packed = PackedMatrix::with_kernel(&b, k, n, n, 1, kernel);
                    assert_eq!(packed.kernel(), kernel);
                    let packed = if with_bias {
                        packed.with_bias(&bias)
                    } else {
                        packed
                    };
                    for parallel in [false, true] {
                        let mut got = vec![f32::NAN; m * n];
                        matmul(&a, m, k, &packed, &mut got, n, parallel);
                        let worst = got
                            .iter()
                            .zip(&want)
                            .map(|(g, w)| (g - w).abs())
                            .fold(0f32, f32::max);
                        assert!(
                            worst < 1e-4 * k as f32,
                            "{kernel} {m}x{k}x{n} bias {with_bias} parallel {parallel}: {worst}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn strided_operands_and_output_columns_outside_n_are_left_alone() {
        // n = 40: a ragged last panel for both panel widths (16 and 32);
        // k = 300 > KC: later k blocks accumulate onto C through masks.
        for (m, k, n) in [(14, 20, 40), (9, 300, 40)] {
            // A with row stride k + 5, B given transposed (column stride k).
            let lda = k + 5;
            let a_wide = values(m * lda, 4);
            let a: Vec<f32> = (0..m)
                .flat_map(|i| a_wide[i * lda..i * lda + k].to_vec())
                .collect();
            let b = values(k * n, 5);
            let b_t: Vec<f32> = (0..n)
                .flat_map(|j| (0..k).map(move |kk| (j, kk)))
                .map(|(j, kk)| b[kk * n + j])
                .collect();
            let want = reference(&a, m, k, &b, n, &vec![0.0; n]);
            for kernel in Kernel::supported_kernels() {
                let packed = PackedMatrix::with_kernel(&b_t, k, n, 1, k, kernel);
                let ldc = n + 3;
                let mut got = vec![7.0f32; m * ldc];
                matmul(&a_wide, m, lda, &packed, &mut got, ldc, true);
                for i in 0..m {
                    for j in 0..n {
                        let diff = (got[i * ldc + j] - want[i * n + j]).abs();
                        assert!(diff < 1e-4 * k as f32, "{kernel} {m}x{k}x{n}: {diff}");
                    }
                    assert_eq!(&got[i * ldc + n..(i + 1) * ldc], &[7.0; 3], "{kernel}");
                }
            }
        }
    }

    #[test]
    fn kernels_round_trip_their_names_and_an_unsupported_one_packs_portable() {
        for kernel in Kernel::ALL {
            assert_eq!(Kernel::from_name(kernel.name()), Some(kernel));
            let packed = PackedMatrix::with_kernel(&[1.0, 2.0], 1, 2, 2, 1, kernel);
            let expect = if kernel.supported() {
                kernel
            } else {
                Kernel::Portable
            };
            assert_eq!(packed.kernel(), expect);
        }
        assert_eq!(Kernel::from_name("sse"), None);
        assert!(Kernel::supported_kernels().contains(&kernel()));
    }
}
