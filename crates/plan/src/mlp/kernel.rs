//! The layer kernels: a portable path over fixed-size arrays, the narrow
//! (dot-product) path, and the SIMD wide path for AVX2 and AVX-512 (module
//! docs of [`super`] for the layout and numerics).

use super::Isa;
use super::layer::Linear;

// Inlined into `Mlp::forward` as when both lived in one module (one codegen
// unit): the portable path is measurably slower behind a call.
#[inline]
pub(super) fn run_layer(
    isa: Isa,
    layer: &Linear,
    x: &[f32],
    xs: usize,
    n: usize,
    y: &mut [f32],
    ys: usize,
) {
    match isa {
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => {
            // SAFETY: `Mlp::isa` is only ever `Avx512` after `Isa::detect` or
            // `Isa::is_supported` confirmed avx512f, avx2 and fma at run time,
            // which is what calling a `target_feature` function requires.
            unsafe { x86::layer_avx512(layer, x, xs, n, y, ys) }
        }
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2Fma => {
            // SAFETY: as above, `Avx2Fma` is only set once avx2 and fma were
            // detected at run time.
            unsafe { x86::layer_avx2(layer, x, xs, n, y, ys) }
        }
        _ => {
            if layer.narrow() {
                narrow_rows::<false>(layer, x, xs, n, y, ys);
            } else {
                wide_portable(layer, x, xs, n, y, ys);
            }
        }
    }
}

/// Portable wide layer: blocks of 3 rows x 8 columns over fixed-size arrays,
/// which the compiler vectorises for the target's baseline.
fn wide_portable(layer: &Linear, x: &[f32], xs: usize, n: usize, y: &mut [f32], ys: usize) {
    let mut r0 = 0;
    while r0 + 3 <= n {
        rows::<false, 3>(layer, x, xs, r0, y, ys);
        r0 += 3;
    }
    while r0 < n {
        rows::<false, 1>(layer, x, xs, r0, y, ys);
        r0 += 1;
    }
}

/// Rows `r0..r0+R` of a wide layer, in column blocks of 8.
#[inline(always)]
fn rows<const FMA: bool, const R: usize>(
    layer: &Linear,
    x: &[f32],
    xs: usize,
    r0: usize,
    y: &mut [f32],
    ys: usize,
) {
    const C: usize = 8;
    let din = layer.in_dim;
    let op = layer.out_pad;
    let xr: [&[f32]; R] = std::array::from_fn(|r| &x[(r0 + r) * xs..][..din]);
    let w = &layer.w[..din * op];
    let mut c0 = 0;
    while c0 < op {
        let b: [f32; C] = chunk(&layer.bias[c0..]);
        let mut acc = [b; R];
        for i in 0..din {
            let wv: [f32; C] = chunk(&w[i * op + c0..]);
            let xv: [f32; R] = std::array::from_fn(|r| xr[r][i]);
            for r in 0..R {
                for c in 0..C {
                    acc[r][c] = madd::<FMA>(xv[r], wv[c], acc[r][c]);
                }
            }
        }
        for (r, a) in acc.iter().enumerate() {
            let dst = &mut y[(r0 + r) * ys + c0..][..C];
            for (d, &v) in dst.iter_mut().zip(a.iter()) {
                *d = layer.act.apply(v);
            }
        }
        c0 += C;
    }
}

/// The SIMD wide layers: one generic kernel over a vector type ([`Lanes`]),
/// instantiated for AVX2 (`__m256`, 8 lanes) and AVX-512 (`__m512`, 16 lanes).
///
/// Wide layers always write rows of `out_pad` columns (`ys == out_pad`);
/// `check` asserts this and every buffer length once, and every pointer below
/// stays inside those lengths: row `r < n` of `x` spans `r * xs .. r * xs +
/// in_dim`, column block `c0 .. c0 + width` lies within `out_pad`, and `w` is
/// `in_dim x out_pad`.
///
/// The generic parts (`layer_blocks`, `Blocks`, `Lanes`, `block`) are
/// `#[inline(always)]` and only ever called from the `#[target_feature]`
/// functions `layer_avx2` / `layer_avx512` and `blk256` / `blk512` (made by
/// `entry_points!`), so they are compiled with those features and the
/// intrinsics inline: the code is the same as two hand-written copies, and
/// the arithmetic (one fused multiply-add per input, in input order) is
/// exactly that of the copies it replaces.
#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    use super::{Linear, narrow_rows};
    use crate::mlp::Activation;

    fn check(layer: &Linear, x: &[f32], xs: usize, n: usize, y: &[f32], ys: usize) {
        let (din, op) = (layer.in_dim, layer.out_pad);
        assert!(ys == op && xs >= din && op % 8 == 0, "kernel: bad strides");
        assert!(
            layer.w.len() == din * op && layer.bias.len() == op,
            "kernel: bad layer"
        );
        if n > 0 {
            assert!(x.len() >= (n - 1) * xs + din, "kernel: input too short");
            assert!(y.len() >= n * ys, "kernel: output too short");
        }
    }

    /// The entry points of one instruction set, both compiled with its
    /// features: the layer, which `run_layer` calls once it has detected them
    /// at run time, and the block function the layer's blocks run in.
    macro_rules! entry_points {
        ($features:literal, $lanes:ty, $layer:ident, $blk:ident) => {
            #[target_feature(enable = $features)]
            pub(super) fn $layer(
                layer: &Linear,
                x: &[f32],
                xs: usize,
                n: usize,
                y: &mut [f32],
                ys: usize,
            ) {
                // SAFETY: the features the lanes need are enabled in this
                // function, whose caller `run_layer` checked them at run time.
                unsafe { layer_blocks::<$lanes>(layer, x, xs, n, y, ys) }
            }

            /// `R` rows x `W * NV` columns from `c0`; returns the width done.
            ///
            /// # Safety
            /// The features are available, and the bounds of [`block`] hold.
            #[target_feature(enable = $features)]
            unsafe fn $blk<const R: usize, const NV: usize>(a: Args<'_>) -> usize {
                // SAFETY: this function's own contract, which is `block`'s.
                unsafe { block::<$lanes, R, NV>(a) }
            }
        };
    }

    entry_points!("avx512f,avx2,fma", Zmm, layer_avx512, blk512);
    entry_points!("avx2,fma", Ymm, layer_avx2, blk256);

    /// The block loop both SIMD layers share: narrow layers go to
    /// `narrow_rows`; wide ones are covered by blocks of up to 4 rows, each
    /// row block swept left to right by the widest blocks that fit.
    ///
    /// # Safety
    /// `B`'s instruction set is available.
    #[inline(always)]
    unsafe fn layer_blocks<B: Blocks>(
        layer: &Linear,
        x: &[f32],
        xs: usize,
        n: usize,
        y: &mut [f32],
        ys: usize,
    ) {
        if layer.narrow() {
            narrow_rows::<true>(layer, x, xs, n, y, ys);
            return;
        }
        check(layer, x, xs, n, y, ys);
        let op = layer.out_pad;
        let mut r0 = 0;
        while r0 < n {
            let r = (n - r0).min(4);
            let mut c0 = 0;
            while c0 < op {
                let (left, a) = (
                    op - c0,
                    Args {
                        layer,
                        x: x[r0 * xs..].as_ptr(),
                        xs,
                        c0,
                        y: y[r0 * ys..].as_mut_ptr(),
                        ys,
                    },
                );
                // SAFETY: rows r0..r0 + r are below `n`, `left` columns
                // remain from `c0` to `out_pad`, and `widest` computes a block
                // no wider than `left` (see the module docs and `check`); the
                // instruction set is this function's contract.
                c0 += unsafe {
                    match r {
                        4 => B::widest::<4>(left, a),
                        3 => B::widest::<3>(left, a),
                        2 => B::widest::<2>(left, a),
                        _ => B::widest::<1>(left, a),
                    }
                };
            }
            r0 += r;
        }
    }

    /// The block shapes of an instruction set.
    trait Blocks {
        /// Computes the widest block of `R` rows that fits in `left` (a
        /// positive multiple of 8) columns from `a.c0`; returns its width.
        ///
        /// # Safety
        /// The instruction set is available, and rows `0..R` and columns
        /// `c0..c0 + left` of the block are in bounds (as for [`block`]).
        unsafe fn widest<const R: usize>(left: usize, a: Args<'_>) -> usize;
    }

    impl Blocks for Zmm {
        #[inline(always)]
        unsafe fn widest<const R: usize>(left: usize, a: Args<'_>) -> usize {
            // SAFETY: each arm's width (16 * NV, or 8 for the ymm block) is at
            // most `left`; the rest is the caller's contract.
            unsafe {
                match left / 16 {
                    4.. => blk512::<R, 4>(a),
                    3 => blk512::<R, 3>(a),
                    2 => blk512::<R, 2>(a),
                    1 => blk512::<R, 1>(a),
                    _ => blk256::<R, 1>(a),
                }
            }
        }
    }

    impl Blocks for Ymm {
        #[inline(always)]
        unsafe fn widest<const R: usize>(left: usize, a: Args<'_>) -> usize {
            // SAFETY: each arm's width (8 * NV) is at most `left`; the rest is
            // the caller's contract.
            unsafe {
                match left / 8 {
                    2.. => blk256::<R, 2>(a),
                    _ => blk256::<R, 1>(a),
                }
            }
        }
    }

    /// One block: `x` and `y` point at the block's first row.
    #[derive(Clone, Copy)]
    struct Args<'a> {
        layer: &'a Linear,
        x: *const f32,
        xs: usize,
        c0: usize,
        y: *mut f32,
        ys: usize,
    }

    /// A vector of `W` f32 lanes and the few operations the kernel needs.
    ///
    /// # Safety
    /// Every method needs the instruction set of its implementation to be
    /// available (the callers are `#[target_feature]` functions); `load` and
    /// `store` need `W` readable / writable values at the pointer.
    trait Lanes {
        type V: Copy;
        /// Lanes per vector.
        const W: usize;
        unsafe fn load(p: *const f32) -> Self::V;
        unsafe fn store(p: *mut f32, v: Self::V);
        unsafe fn splat(x: f32) -> Self::V;
        /// `a * b + c`, rounded once.
        unsafe fn fmadd(a: Self::V, b: Self::V, c: Self::V) -> Self::V;
        /// `v` where `v >= 0` (or NaN), `v * slope` where `v < 0`.
        unsafe fn leaky_relu(v: Self::V, slope: f32) -> Self::V;
    }

    /// AVX2 + FMA: 8 lanes.
    struct Ymm;
    /// AVX-512F: 16 lanes.
    struct Zmm;

    /// Implements [`Lanes`] by the given intrinsics.
    macro_rules! lanes {
        ($lanes:ty, $v:ty, $w:literal, $load:ident, $store:ident, $splat:ident, $fmadd:ident, $leaky:ident) => {
            impl Lanes for $lanes {
                type V = $v;
                const W: usize = $w;
                #[inline(always)]
                unsafe fn load(p: *const f32) -> $v {
                    // SAFETY: the trait's contract (the ISA, `W` values at `p`).
                    unsafe { $load(p) }
                }
                #[inline(always)]
                unsafe fn store(p: *mut f32, v: $v) {
                    // SAFETY: the trait's contract (the ISA, `W` values at `p`).
                    unsafe { $store(p, v) }
                }
                #[inline(always)]
                unsafe fn splat(x: f32) -> $v {
                    // SAFETY: the trait's contract (the ISA).
                    unsafe { $splat(x) }
                }
                #[inline(always)]
                unsafe fn fmadd(a: $v, b: $v, c: $v) -> $v {
                    // SAFETY: the trait's contract (the ISA).
                    unsafe { $fmadd(a, b, c) }
                }
                #[inline(always)]
                unsafe fn leaky_relu(v: $v, slope: f32) -> $v {
                    // SAFETY: the trait's contract (the ISA).
                    unsafe { $leaky(v, slope) }
                }
            }
        };
    }

    lanes!(
        Ymm,
        __m256,
        8,
        _mm256_loadu_ps,
        _mm256_storeu_ps,
        _mm256_set1_ps,
        _mm256_fmadd_ps,
        leaky_relu_256
    );
    lanes!(
        Zmm,
        __m512,
        16,
        _mm512_loadu_ps,
        _mm512_storeu_ps,
        _mm512_set1_ps,
        _mm512_fmadd_ps,
        leaky_relu_512
    );

    /// LeakyReLU on 8 lanes: compare, scale, blend.
    ///
    /// # Safety
    /// avx is available.
    #[inline(always)]
    unsafe fn leaky_relu_256(v: __m256, slope: f32) -> __m256 {
        // SAFETY: the caller's contract (avx).
        unsafe {
            let neg = _mm256_cmp_ps::<_CMP_LT_OQ>(v, _mm256_setzero_ps());
            let scaled = _mm256_mul_ps(v, _mm256_set1_ps(slope));
            _mm256_blendv_ps(v, scaled, neg)
        }
    }

    /// LeakyReLU on 16 lanes: a masked multiply of the negative lanes.
    ///
    /// # Safety
    /// avx512f is available.
    #[inline(always)]
    unsafe fn leaky_relu_512(v: __m512, slope: f32) -> __m512 {
        // SAFETY: the caller's contract (avx512f).
        unsafe {
            let neg = _mm512_cmp_ps_mask::<_CMP_LT_OQ>(v, _mm512_setzero_ps());
            _mm512_mask_mul_ps(v, neg, v, _mm512_set1_ps(slope))
        }
    }

    /// `R` rows x `S::W * NV` columns from `c0`; returns the width done.
    ///
    /// # Safety
    /// `S`'s instruction set is available; rows `0..R` of `a.x` (stride `a.xs`,
    /// `in_dim` values each) and of `a.y` (stride `a.ys`, columns `c0..c0 +
    /// S::W * NV`) are in bounds, and `c0 + S::W * NV <= out_pad`.
    #[inline(always)]
    unsafe fn block<S: Lanes, const R: usize, const NV: usize>(a: Args<'_>) -> usize {
        let l = a.layer;
        let (din, op) = (l.in_dim, l.out_pad);
        let w_lanes = S::W;
        // SAFETY: all offsets are within the bounds stated above.
        unsafe {
            let w = l.w.as_ptr().add(a.c0);
            let b = l.bias.as_ptr().add(a.c0);
            let bias: [S::V; NV] = std::array::from_fn(|v| S::load(b.add(w_lanes * v)));
            let mut acc = [bias; R];
            for i in 0..din {
                let wr = w.add(i * op);
                let wv: [S::V; NV] = std::array::from_fn(|v| S::load(wr.add(w_lanes * v)));
                for (r, acc_r) in acc.iter_mut().enumerate() {
                    let xv = S::splat(*a.x.add(r * a.xs + i));
                    for v in 0..NV {
                        acc_r[v] = S::fmadd(xv, wv[v], acc_r[v]);
                    }
                }
            }
            for (r, acc_r) in acc.iter().enumerate() {
                let yr = a.y.add(r * a.ys + a.c0);
                for (v, &val) in acc_r.iter().enumerate() {
                    let out = match l.act {
                        Activation::LeakyRelu { slope } => S::leaky_relu(val, slope),
                        _ => val,
                    };
                    S::store(yr.add(w_lanes * v), out);
                    if l.act == Activation::Tanh {
                        for k in 0..w_lanes {
                            let p = yr.add(w_lanes * v + k);
                            *p = (*p).tanh();
                        }
                    }
                }
            }
        }
        w_lanes * NV
    }
}

#[inline(always)]
fn madd<const FMA: bool>(a: f32, b: f32, c: f32) -> f32 {
    if FMA { a.mul_add(b, c) } else { a * b + c }
}

/// The first `N` values of `s` as an array (callers guarantee the length).
#[inline(always)]
fn chunk<const N: usize>(s: &[f32]) -> [f32; N] {
    match s.first_chunk::<N>() {
        Some(c) => *c,
        None => panic!("kernel block past the end of a buffer"),
    }
}

/// Layers with fewer than 8 outputs: one dot product per output, 16 lanes of
/// partial sums reduced in a fixed order.
#[inline(always)]
fn narrow_rows<const FMA: bool>(
    layer: &Linear,
    x: &[f32],
    xs: usize,
    n: usize,
    y: &mut [f32],
    ys: usize,
) {
    const L: usize = 16;
    let din = layer.in_dim;
    for r in 0..n {
        let xr = &x[r * xs..][..din];
        for (o, wrow) in layer.w.chunks_exact(din).enumerate() {
            let mut acc = [0.0f32; L];
            let xc = xr.chunks_exact(L);
            let wc = wrow.chunks_exact(L);
            let (xt, wt) = (xc.remainder(), wc.remainder());
            for (xv, wv) in xc.zip(wc) {
                for l in 0..L {
                    acc[l] = madd::<FMA>(xv[l], wv[l], acc[l]);
                }
            }
            for (l, (&xv, &wv)) in xt.iter().zip(wt).enumerate() {
                acc[l] = madd::<FMA>(xv, wv, acc[l]);
            }
            let mut width = L;
            while width > 1 {
                width /= 2;
                for l in 0..width {
                    acc[l] += acc[l + width];
                }
            }
            y[r * ys + o] = layer.act.apply(layer.bias[o] + acc[0]);
        }
    }
}
