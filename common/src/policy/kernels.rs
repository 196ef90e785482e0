//! The numeric kernels under the hand-written forward/backward: the three matrix-product
//! layouts a linear layer needs (on the `gemm` crate, whose AVX-512 kernels the `x86-v4` feature
//! turns on) and a fused ELU whose backward reads the layer's output, so no pre-activation is
//! kept.
//!
//! All matrices are row-major `[rows, cols]`; weights are `[out, in]` as in torch's `Linear`.

use gemm::Parallelism;

/// `dst (+)= lhs · rhs` for an `[m, k]` by `[k, n]` product into the row-major `[m, n]` `dst`
/// (row stride `dst_row`); `lhs` and `rhs` are (pointer, column stride, row stride), so
/// transposes are strides, never copies. The one call into `gemm` the kernels share.
///
/// # Safety
/// Every element the strides address lies inside the buffer its pointer points into.
unsafe fn product(
    (m, n, k): (usize, usize, usize),
    dst: *mut f32,
    dst_row: usize,
    accumulate: bool,
    (lhs, lhs_col, lhs_row): (*const f32, usize, usize),
    (rhs, rhs_col, rhs_row): (*const f32, usize, usize),
    par: Parallelism,
) {
    // SAFETY: forwarded from the caller.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst,
            1,
            dst_row as isize,
            accumulate,
            lhs,
            lhs_col as isize,
            lhs_row as isize,
            rhs,
            rhs_col as isize,
            rhs_row as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            par,
        );
    }
}

/// `y += x · wᵀ`: `y` is `[m, n]` (pre-filled with the bias), `x` is `[m, k]`, `w` is `[n, k]`.
pub fn linear_forward(
    y: &mut [f32],
    x: &[f32],
    w: &[f32],
    (m, n, k): (usize, usize, usize),
    par: Parallelism,
) {
    assert!(y.len() == m * n && x.len() == m * k && w.len() == n * k, "linear_forward shapes");
    // SAFETY: the asserted lengths cover every element the strides address.
    unsafe { product((m, n, k), y.as_mut_ptr(), n, true, (x.as_ptr(), 1, k), (w.as_ptr(), k, 1), par) }
}

/// `dw (+)= dyᵀ · x`: `dw` is `[n, k]`, `dy` is `[m, n]`, `x` is `[m, k]`.
pub fn grad_weight(
    dw: &mut [f32],
    dy: &[f32],
    x: &[f32],
    (m, n, k): (usize, usize, usize),
    accumulate: bool,
    par: Parallelism,
) {
    assert!(dw.len() == n * k && dy.len() == m * n && x.len() == m * k, "grad_weight shapes");
    // SAFETY: as above.
    unsafe {
        product((n, k, m), dw.as_mut_ptr(), k, accumulate, (dy.as_ptr(), n, 1), (x.as_ptr(), 1, k), par)
    }
}

/// `dx = dy · w[:, cols]`: the gradient of the layer input's columns `cols` only (the rest of
/// the input needs none). `dx` is `[m, cols.len()]`, `dy` is `[m, n]`, `w` is `[n, k]`.
pub fn grad_input(
    dx: &mut [f32],
    dy: &[f32],
    w: &[f32],
    (m, n, k): (usize, usize, usize),
    cols: std::ops::Range<usize>,
    par: Parallelism,
) {
    let c = cols.len();
    assert!(dx.len() == m * c && dy.len() == m * n && w.len() == n * k && cols.end <= k, "grad_input shapes");
    // SAFETY: as above; the column window lies inside each row of `w`.
    unsafe {
        let w = w.as_ptr().add(cols.start);
        product((m, c, n), dx.as_mut_ptr(), c, false, (dy.as_ptr(), 1, n), (w, 1, k), par);
    }
}

/// Fills each row of `y` (`[rows, b.len()]`) with the bias `b`.
pub fn fill_rows(y: &mut [f32], b: &[f32]) {
    for row in y.chunks_exact_mut(b.len()) {
        row.copy_from_slice(b);
    }
}

/// `db (+)= Σ_rows dy`, `dy` being `[rows, db.len()]`.
pub fn col_sums(db: &mut [f32], dy: &[f32], accumulate: bool) {
    if !accumulate {
        db.fill(0.0);
    }
    for row in dy.chunks_exact(db.len()) {
        for (d, g) in db.iter_mut().zip(row) {
            *d += g;
        }
    }
}

/// Runs `$body` compiled for AVX-512, else AVX2+FMA, else the baseline, chosen at run time: the
/// workspace builds for generic x86-64, and these loops only vectorise well with wide registers.
macro_rules! dispatch {
    ($name:ident($($arg:ident: $ty:ty),*) $body:block) => {
        pub fn $name($($arg: $ty),*) {
            #[inline(always)]
            fn body($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                fn wide($($arg: $ty),*) { body($($arg),*) }
                #[target_feature(enable = "avx2,fma")]
                fn mid($($arg: $ty),*) { body($($arg),*) }
                if is_x86_feature_detected!("avx512f") {
                    // SAFETY: the CPU has the features `wide` was compiled for.
                    return unsafe { wide($($arg),*) };
                }
                if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
                    // SAFETY: as above.
                    return unsafe { mid($($arg),*) };
                }
            }
            body($($arg),*)
        }
    };
}

dispatch!(elu_forward(x: &mut [f32]) {
    for v in x.iter_mut() {
        let e = exp(v.min(0.0)) - 1.0;
        *v = if *v > 0.0 { *v } else { e };
    }
});

dispatch!(elu_backward(g: &mut [f32], y: &[f32]) {
    // For y = ELU(x): dy/dx = 1 where x > 0, else exp(x) = y + 1.
    for (g, &y) in g.iter_mut().zip(y) {
        *g *= if y > 0.0 { 1.0 } else { y + 1.0 };
    }
});

/// `exp(x)` in branch-free form so the ELU loop vectorises (Cephes `expf`: Cody–Waite range
/// reduction, degree-5 polynomial, exponent by bit assembly); relative error ~1e-7.
#[inline(always)]
fn exp(x: f32) -> f32 {
    let x = x.clamp(-87.3, 88.3);
    let n = (x * std::f32::consts::LOG2_E + 0.5).floor();
    let r = x - n * 0.693_359_4 - n * -2.121_944_4e-4;
    let p = 1.987_569_1e-4_f32;
    let p = p * r + 1.398_2e-3;
    let p = p * r + 8.333_452e-3;
    let p = p * r + 4.166_579_6e-2;
    let p = p * r + 0.166_666_65;
    let p = p * r + 0.5;
    let e = p * r * r + r + 1.0;
    e * f32::from_bits(((n as i32 + 127) as u32) << 23)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_matches_std() {
        for i in -8700..=800 {
            let x = i as f32 * 0.01;
            let (got, want) = (exp(x), x.exp());
            assert!((got - want).abs() <= 3e-7 * want.max(f32::MIN_POSITIVE), "exp({x}): {got} vs {want}");
        }
    }

    #[test]
    fn elu_forward_and_backward() {
        let mut x = vec![-3.0, -0.5, 0.0, 0.25, 4.0];
        elu_forward(&mut x);
        let want = [(-3.0f32).exp() - 1.0, (-0.5f32).exp() - 1.0, 0.0, 0.25, 4.0];
        for (g, w) in x.iter().zip(want) {
            assert!((g - w).abs() < 1e-6);
        }
        let mut g = vec![1.0; 5];
        elu_backward(&mut g, &x);
        let want = [(-3.0f32).exp(), (-0.5f32).exp(), 1.0, 1.0, 1.0];
        for (g, w) in g.iter().zip(want) {
            assert!((g - w).abs() < 1e-6);
        }
    }

    #[test]
    fn matmul_layouts() {
        // x [2,3], w [4,3] (torch layout), y = x wᵀ [2,4].
        let x = [1.0, 2.0, 3.0, -1.0, 0.5, 2.0];
        let w: Vec<f32> = (0..12).map(|i| i as f32 * 0.5 - 2.0).collect();
        let naive = |i: usize, j: usize| (0..3).map(|t| x[i * 3 + t] * w[j * 3 + t]).sum::<f32>();
        let mut y = vec![1.0; 8];
        linear_forward(&mut y, &x, &w, (2, 4, 3), Parallelism::None);
        for i in 0..2 {
            for j in 0..4 {
                assert!((y[i * 4 + j] - 1.0 - naive(i, j)).abs() < 1e-5);
            }
        }
        let dy: Vec<f32> = (0..8).map(|i| i as f32 - 3.0).collect();
        let mut dw = vec![0.0; 12];
        grad_weight(&mut dw, &dy, &x, (2, 4, 3), false, Parallelism::None);
        for j in 0..4 {
            for t in 0..3 {
                let want: f32 = (0..2).map(|i| dy[i * 4 + j] * x[i * 3 + t]).sum();
                assert!((dw[j * 3 + t] - want).abs() < 1e-5);
            }
        }
        let mut dx = vec![0.0; 4];
        grad_input(&mut dx, &dy, &w, (2, 4, 3), 1..3, Parallelism::None);
        for i in 0..2 {
            for c in 0..2 {
                let want: f32 = (0..4).map(|j| dy[i * 4 + j] * w[j * 3 + 1 + c]).sum();
                assert!((dx[i * 2 + c] - want).abs() < 1e-5);
            }
        }
    }
}
