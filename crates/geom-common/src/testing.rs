//! Finite-difference derivative checks for tests (feature `test-utils`).
//!
//! Every check compares an analytic directional derivative with the central
//! difference $\frac{f(x + h d) - f(x - h d)}{2h}$ along a seeded random unit
//! direction $d$, for $h = 10^{-2}, 10^{-3}, \dots, 10^{-6}$ and also for
//! each $h/2$. The truncation error of a central difference is
//! $O(h^2)$, so halving $h$ divides it by about 4 until rounding error
//! (about $\varepsilon/h$) takes over; [`FdReport`] exposes both the errors
//! and these ratios so tests can assert on them.
//!
//! Gradient checks compare the scalar $g^\top d$; Hessian checks compare the
//! vector $H d$ with the central difference of gradients, in the 2-norm.
//!
//! [`with_threads`] runs a closure on a rayon pool of a given size, for the
//! tests that results do not depend on the thread count.

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use crate::assembly::{Assembler, ElementEnergy, HessianPattern, PsdProjection};
use nalgebra::DMatrix;

/// `f` run inside a rayon thread pool of `threads` threads.
///
/// # Panics
/// If the pool cannot be built.
pub fn with_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool")
        .install(f)
}

/// The step sizes every check uses.
pub const STEPS: [f64; 5] = [1e-2, 1e-3, 1e-4, 1e-5, 1e-6];

/// One step size of a finite-difference check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FdSample {
    /// Step $h$.
    pub h: f64,
    /// Error $\|\mathrm{fd}_h - \mathrm{analytic}\|$ at $h$.
    pub error: f64,
    /// The same at $h/2$.
    pub error_half: f64,
}

impl FdSample {
    /// `error / error_half`, about 4 while truncation error dominates
    /// (`NaN` when both vanish).
    pub fn ratio(&self) -> f64 {
        self.error / self.error_half
    }
}

/// The result of a finite-difference check.
#[derive(Debug, Clone, PartialEq)]
pub struct FdReport {
    /// Norm of the analytic quantity checked ($|g^\top d|$ or $\|H d\|$).
    pub analytic_norm: f64,
    /// Norm of the full analytic gradient (gradient checks) or of $H d$
    /// (Hessian checks): the scale of relative errors is
    /// `max(reference_norm, 1)`.
    pub reference_norm: f64,
    /// One sample per entry of [`STEPS`].
    pub samples: Vec<FdSample>,
}

impl FdReport {
    /// Smallest error over all step sizes (halved ones included).
    pub fn best_error(&self) -> f64 {
        self.samples
            .iter()
            .flat_map(|s| [s.error, s.error_half])
            .fold(f64::INFINITY, f64::min)
    }

    /// [`best_error`](Self::best_error) divided by `max(reference_norm, 1)`.
    pub fn best_relative_error(&self) -> f64 {
        self.best_error() / self.reference_norm.max(1.0)
    }

    /// Whether some step shows second-order convergence: a halving ratio in
    /// `[3, 5]` while the error is above rounding level. Exact for quadratic
    /// functions' gradients (no truncation error), so only meaningful for
    /// energies with non-zero third derivatives.
    pub fn second_order_observed(&self) -> bool {
        let floor = 1e-9 * self.reference_norm.max(1.0);
        self.samples
            .iter()
            .any(|s| s.error_half > floor && (3.0..=5.0).contains(&s.ratio()))
    }

    /// Asserts that the checked quantity is non-zero and that the best
    /// relative error is at most `tol`.
    #[track_caller]
    pub fn assert_ok(&self, tol: f64) {
        assert!(
            self.analytic_norm > 0.0,
            "the checked derivative vanishes; the check is vacuous: {self:?}"
        );
        assert!(
            self.best_relative_error() <= tol,
            "finite-difference error {:e} > {tol:e}: {self:?}",
            self.best_relative_error()
        );
    }
}

/// A seeded random unit vector of length `n` with zeros where `mask` is
/// false (all entries when `mask` is `None`).
pub fn random_direction(n: usize, seed: u64, mask: Option<&[bool]>) -> Vec<f64> {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut d: Vec<f64> = (0..n)
        .map(|i| {
            let v = rng.random_range(-1.0..1.0);
            if mask.is_none_or(|m| m[i]) { v } else { 0.0 }
        })
        .collect();
    let norm = d.iter().map(|v| v * v).sum::<f64>().sqrt();
    if norm > 0.0 {
        d.iter_mut().for_each(|v| *v /= norm);
    }
    d
}

fn shifted(x: &[f64], d: &[f64], t: f64) -> Vec<f64> {
    x.iter().zip(d).map(|(a, b)| a + t * b).collect()
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|a| a * a).sum::<f64>().sqrt()
}

/// Checks `gradient` against central differences of `value` at `x` along a
/// random direction drawn from `seed`.
pub fn check_gradient(
    value: impl Fn(&[f64]) -> f64,
    gradient: impl Fn(&[f64]) -> Vec<f64>,
    x: &[f64],
    seed: u64,
) -> FdReport {
    let d = random_direction(x.len(), seed, None);
    let g = gradient(x);
    let analytic: f64 = g.iter().zip(&d).map(|(a, b)| a * b).sum();
    let error = |h: f64| {
        let fd = (value(&shifted(x, &d, h)) - value(&shifted(x, &d, -h))) / (2.0 * h);
        (fd - analytic).abs()
    };
    FdReport {
        analytic_norm: analytic.abs(),
        reference_norm: norm(&g),
        samples: STEPS
            .iter()
            .map(|&h| FdSample {
                h,
                error: error(h),
                error_half: error(h / 2.0),
            })
            .collect(),
    }
}

/// Checks `hessian_times(x, d)` $= H(x)\,d$ against central differences of
/// `gradient` at `x` along a random direction drawn from `seed` that is zero
/// where `mask` is false. Only entries where `mask` is true are compared.
pub fn check_hessian(
    gradient: impl Fn(&[f64]) -> Vec<f64>,
    hessian_times: impl Fn(&[f64], &[f64]) -> Vec<f64>,
    x: &[f64],
    mask: Option<&[bool]>,
    seed: u64,
) -> FdReport {
    let d = random_direction(x.len(), seed, mask);
    let keep = |i: usize| mask.is_none_or(|m| m[i]);
    let hd: Vec<f64> = hessian_times(x, &d)
        .into_iter()
        .enumerate()
        .map(|(i, v)| if keep(i) { v } else { 0.0 })
        .collect();
    let error = |h: f64| {
        let (gp, gm) = (gradient(&shifted(x, &d, h)), gradient(&shifted(x, &d, -h)));
        let diff: Vec<f64> = (0..x.len())
            .map(|i| {
                if keep(i) {
                    (gp[i] - gm[i]) / (2.0 * h) - hd[i]
                } else {
                    0.0
                }
            })
            .collect();
        norm(&diff)
    };
    FdReport {
        analytic_norm: norm(&hd),
        reference_norm: norm(&hd),
        samples: STEPS
            .iter()
            .map(|&h| FdSample {
                h,
                error: error(h),
                error_half: error(h / 2.0),
            })
            .collect(),
    }
}

/// Gradient check of element `e` of `energy` at local coordinates `x_e`.
pub fn check_element_gradient<E: ElementEnergy + ?Sized>(
    energy: &E,
    e: usize,
    x_e: &[f64],
    seed: u64,
) -> FdReport {
    check_gradient(
        |x| energy.element_value(e, x),
        |x| {
            let mut g = vec![0.0; x.len()];
            energy.element_gradient_into(e, x, &mut g);
            g
        },
        x_e,
        seed,
    )
}

/// Hessian check of element `e` of `energy` at local coordinates `x_e`.
pub fn check_element_hessian<E: ElementEnergy + ?Sized>(
    energy: &E,
    e: usize,
    x_e: &[f64],
    seed: u64,
) -> FdReport {
    check_hessian(
        |x| {
            let mut g = vec![0.0; x.len()];
            energy.element_gradient_into(e, x, &mut g);
            g
        },
        |x, d| {
            let n = x.len();
            let mut h = DMatrix::zeros(n, n);
            energy.element_hessian_into(e, x, h.as_view_mut());
            (h * nalgebra::DVector::from_column_slice(d))
                .as_slice()
                .to_vec()
        },
        x_e,
        None,
        seed,
    )
}

/// Gradient check of the assembled energy at `x` (full length).
pub fn check_energy_gradient<E: ElementEnergy + ?Sized>(
    energy: &E,
    pattern: &HessianPattern,
    x: &[f64],
    seed: u64,
) -> FdReport {
    let assembler = std::cell::RefCell::new(Assembler::new(pattern.clone()));
    check_gradient(
        |x| assembler.borrow_mut().value(energy, x),
        |x| {
            let mut g = vec![0.0; x.len()];
            assembler.borrow_mut().gradient_into(energy, x, &mut g);
            g
        },
        x,
        seed,
    )
}

/// Hessian check of the assembled reduced Hessian at `x`: the direction is
/// zero on the pattern's removed DOFs and only free entries are compared.
pub fn check_energy_hessian<E: ElementEnergy + ?Sized>(
    energy: &E,
    pattern: &HessianPattern,
    x: &[f64],
    seed: u64,
) -> FdReport {
    let assembler = std::cell::RefCell::new(Assembler::new(pattern.clone()));
    let mask: Vec<bool> = (0..pattern.num_dofs())
        .map(|d| pattern.reduced_index(d).is_some())
        .collect();
    check_hessian(
        |x| {
            let mut g = vec![0.0; x.len()];
            assembler.borrow_mut().gradient_into(energy, x, &mut g);
            g
        },
        |x, d| {
            let mut values = pattern.new_values();
            assembler
                .borrow_mut()
                .hessian_into(energy, x, PsdProjection::None, &mut values);
            let mut d_free = vec![0.0; pattern.num_free()];
            pattern.gather_free(d, &mut d_free);
            let mut hd_free = vec![0.0; pattern.num_free()];
            pattern.sym_mul_into(&values, &d_free, &mut hd_free);
            let mut hd = vec![0.0; x.len()];
            pattern.scatter_free(&hd_free, &mut hd);
            hd
        },
        x,
        Some(&mask),
        seed,
    )
}
