//! Norm-optimal ILC against the lifted dense solution (nalgebra), convergence on exact and
//! mismatched models, the projection onto a correction limit, the current-cycle form, errors,
//! memory and in-place construction.
#![allow(clippy::needless_range_loop, missing_docs)]
#![cfg(test)]

use core::f64::consts::PI;
use core::mem::size_of;
use ilc::{IlcError, LtvSample, LtvSystem, NormOptimal, NormOptimalConfig};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

const NX: usize = 3;
type Sample = LtvSample<NX>;
/// Capacity of the learners in these tests (cycles use up to this many samples).
const CAP: usize = 256;
type Learner = NormOptimal<CAP, NX>;

static STATIC_LEARNER: NormOptimal<16, NX> = NormOptimal::empty();

fn config(q: f64, r: f64, s: f64) -> NormOptimalConfig {
    NormOptimalConfig {
        error_weight: q,
        change_weight: r,
        effort_weight: s,
        correction_limit: None,
    }
}

fn boxed() -> Box<Learner> {
    let mut slot = Box::<Learner>::new_uninit();
    Learner::init_in_place(&mut slot);
    // SAFETY: init_in_place initialised every field.
    unsafe { slot.assume_init() }
}

/// A random LTV system: A_t a fixed random matrix plus a random per-sample part, scaled so
/// ‖A_t‖_F ≤ 0.9 (hence stable along any sequence); b, c random; d random or 0.
fn random_system(seed: u64, n: usize, feedthrough: bool) -> Vec<Sample> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut base = [[0.0; NX]; NX];
    for row in &mut base {
        for v in row {
            *v = rng.random_range(-1.0..1.0);
        }
    }
    (0..n)
        .map(|_| {
            let mut a = base;
            for row in &mut a {
                for v in row {
                    *v += 0.3 * rng.random_range(-1.0..1.0);
                }
            }
            let frob = a.iter().flatten().map(|v| v * v).sum::<f64>().sqrt();
            let shrink = 0.9 / frob.max(0.9);
            for row in &mut a {
                for v in row {
                    *v *= shrink;
                }
            }
            LtvSample {
                a,
                b: core::array::from_fn(|_| rng.random_range(-1.0..1.0)),
                c: core::array::from_fn(|_| rng.random_range(-1.0..1.0)),
                d: if feedthrough {
                    rng.random_range(-1.0..1.0)
                } else {
                    0.0
                },
            }
        })
        .collect()
}

fn random_vector(seed: u64, n: usize, scale: f64) -> Vec<f64> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    (0..n)
        .map(|_| scale * rng.random_range(-1.0..1.0))
        .collect()
}

const TS: f64 = 1e-3;

/// Computed torque with PID on one link, the correction added to the position reference
/// (serial injection), Euler-discretised at 1 ms. State (θ, θ̇, ∫(u − θ)) as deviations from
/// the planned motion, output θ. `inertia_ratio` = controller's inertia / true inertia: the
/// commanded acceleration is realised × that ratio, which varies ±30 % along the cycle as a
/// four-bar's reduced inertia does. PID for a 10-Hz, ζ = 0.7 closed loop.
fn computed_torque_loop(n: usize, inertia_ratio: f64) -> Vec<Sample> {
    let wn = 2.0 * PI * 10.0;
    let (kp, kd, ki) = (wn * wn, 2.0 * 0.7 * wn, 0.1 * wn * wn * wn);
    (0..n)
        .map(|t| {
            let gamma = inertia_ratio * (1.0 + 0.3 * (2.0 * PI * t as f64 / n as f64).sin());
            LtvSample {
                a: [
                    [1.0, TS, 0.0],
                    [-TS * gamma * kp, 1.0 - TS * gamma * kd, TS * gamma * ki],
                    [-TS, 0.0, 1.0],
                ],
                b: [0.0, TS * gamma * kp, TS],
                c: [1.0, 0.0, 0.0],
                d: 0.0,
            }
        })
        .collect()
}

/// The error the computed-torque loop leaves without learning: a smooth move that starts at
/// rest (so nothing falls on the first two, unlearnable, samples) plus a 15-Hz ripple.
fn smooth_error(n: usize) -> Vec<f64> {
    (0..n)
        .map(|t| {
            let x = t as f64 / n as f64;
            let s = (PI * x).sin();
            1e-2 * s * s + 2e-3 * s * s * (2.0 * PI * 15.0 * t as f64 * TS).sin()
        })
        .collect()
}

/// Lifted G of the model, column by column from the definition: an impulse at sample j gives
/// d_j at j, then c_t x_t with x_{j+1} = b_j, x_{t+1} = A_t x_t.
fn lifted(sys: &[Sample]) -> DMatrix<f64> {
    let n = sys.len();
    let mut g = DMatrix::zeros(n, n);
    for j in 0..n {
        g[(j, j)] = sys[j].d;
        let mut x = Vector3::from_column_slice(&sys[j].b);
        for t in j + 1..n {
            g[(t, j)] = Vector3::from_column_slice(&sys[t].c).dot(&x);
            x = Matrix3::from_fn(|r, c| sys[t].a[r][c]) * x;
        }
    }
    g
}

/// The lifted norm-optimal step u_{k+1} = u_k + (qGᵀG + (r+s)I)⁻¹(qGᵀe_k − s u_k).
fn lifted_update(g: &DMatrix<f64>, e: &[f64], u: &[f64], cfg: NormOptimalConfig) -> DVector<f64> {
    let n = e.len();
    let (q, r, s) = (cfg.error_weight, cfg.change_weight, cfg.effort_weight);
    let e = DVector::from_column_slice(e);
    let u = DVector::from_column_slice(u);
    let m = g.transpose() * g * q + DMatrix::identity(n, n) * (r + s);
    let rhs = g.transpose() * e * q - &u * s;
    &u + m
        .cholesky()
        .expect("q GᵀG + (r+s)I is positive definite")
        .solve(&rhs)
}

fn norm(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// The "true plant" of a test: e = reference − G_true u.
fn plant_error(g_true: &DMatrix<f64>, reference: &[f64], u: &[f64]) -> Vec<f64> {
    let y = g_true * DVector::from_column_slice(u);
    reference.iter().zip(y.iter()).map(|(r, y)| r - y).collect()
}

/// Runs `iterations` cycles of the feedforward update on a plant with lifted map `g_true`,
/// the learner using `model`. Returns ‖e_k‖ for k = 0 … iterations.
fn run(
    model: &[Sample],
    g_true: &DMatrix<f64>,
    reference: &[f64],
    cfg: NormOptimalConfig,
    iterations: usize,
) -> Vec<f64> {
    let n = reference.len();
    let mut learner = boxed();
    learner.configure(cfg, n).unwrap();
    let mut u = vec![0.0; n];
    let mut norms = Vec::new();
    for _ in 0..iterations {
        let e = plant_error(g_true, reference, &u);
        norms.push(norm(&e));
        learner.update(model, &e, &mut u, None).unwrap();
    }
    norms.push(norm(&plant_error(g_true, reference, &u)));
    norms
}

// (a) ------------------------------------------------------------------------------------

#[test]
fn riccati_update_matches_the_lifted_solution() {
    let cases = [
        // (seed, samples, feedthrough, q, r, s)
        (1, 50, false, 1.0, 1e-2, 0.0),
        (2, 120, true, 1.0, 1e-2, 0.0),
        (3, 200, false, 2.0, 0.5, 0.0),
        (4, 200, true, 1.0, 1e-3, 0.1),
        (5, 80, false, 1.0, 1e-1, 1e-2),
        (6, 150, true, 3.0, 1.0, 2.0),
    ];
    for (seed, n, feedthrough, q, r, s) in cases {
        let sys = random_system(seed, n, feedthrough);
        let cfg = config(q, r, s);
        let e = random_vector(seed + 100, n, 1.0);
        let u0 = random_vector(seed + 200, n, 0.5);
        let expected = lifted_update(&lifted(&sys), &e, &u0, cfg);

        let mut learner = boxed();
        learner.configure(cfg, n).unwrap();
        let mut u = u0.clone();
        let mut predicted = vec![0.0; n];
        let report = learner
            .update(sys.as_slice(), &e, &mut u, Some(&mut predicted))
            .unwrap();

        let step = (&expected - DVector::from_column_slice(&u0)).norm();
        let diff = (&expected - DVector::from_column_slice(&u)).norm();
        assert!(
            diff <= 1e-10 * step,
            "seed {seed}, N {n}: |u − u_lifted| = {diff:e}, |step| = {step:e}"
        );
        // The model's predicted error is e_k − G Δ.
        let g = lifted(&sys);
        let lifted_pred =
            DVector::from_column_slice(&e) - &g * (&expected - DVector::from_column_slice(&u0));
        let pred_diff = (lifted_pred.clone() - DVector::from_column_slice(&predicted)).norm();
        assert!(
            pred_diff <= 1e-10 * lifted_pred.norm(),
            "seed {seed}: predicted error off by {pred_diff:e}"
        );
        let rms = lifted_pred.norm() / (n as f64).sqrt();
        assert!((report.predicted_error_rms - rms).abs() <= 1e-10 * rms);
        assert!((report.error_rms - norm(&e) / (n as f64).sqrt()).abs() <= 1e-12);
        assert_eq!(report.clipped_samples, 0);
        assert_eq!(learner.last_change().len(), n);
    }
}

#[test]
fn riccati_update_matches_the_lifted_solution_on_the_computed_torque_loop() {
    let n = 200;
    let sys = computed_torque_loop(n, 1.0);
    for cfg in [config(1.0, 1e-2, 0.0), config(1.0, 1e-4, 1e-3)] {
        let e = smooth_error(n);
        let u0 = random_vector(7, n, 1e-3);
        let expected = lifted_update(&lifted(&sys), &e, &u0, cfg);
        let mut learner = boxed();
        learner.configure(cfg, n).unwrap();
        let mut u = u0.clone();
        learner.update(sys.as_slice(), &e, &mut u, None).unwrap();
        let step = (&expected - DVector::from_column_slice(&u0)).norm();
        let diff = (&expected - DVector::from_column_slice(&u)).norm();
        assert!(diff <= 1e-10 * step, "{cfg:?}: {diff:e} vs step {step:e}");
    }
}

// (b) ------------------------------------------------------------------------------------

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// On the exact model (s = 0) every iteration is e_{k+1} = L e_k with
    /// L = I − G(GᵀG + (r/q)I)⁻¹Gᵀ = (I + (q/r)GGᵀ)⁻¹, symmetric with eigenvalues in (0, 1]:
    /// the 2-norm never grows, the measured ratio is the lifted one, the part of the error
    /// outside range(G) never changes, and the part inside shrinks at least by
    /// 1/(1 + (q/r)σ²_min) (σ_min the smallest nonzero singular value of G).
    #[test]
    fn exact_model_converges_monotonically_at_the_lifted_rate(
        seed in 0u64..1_000_000, n in 40usize..120, log_r in -3.0f64..0.0,
        feedthrough in proptest::bool::ANY,
    ) {
        let sys = random_system(seed, n, feedthrough);
        let cfg = config(1.0, 10f64.powf(log_r), 0.0);
        let rho = cfg.change_weight / cfg.error_weight;
        let g = lifted(&sys);
        let reference = random_vector(seed ^ 0xA5A5, n, 1.0);

        let svd = g.clone().svd(true, false);
        let left = svd.u.as_ref().unwrap();
        let sigma_max = svd.singular_values.max();
        let tol = 1e-9 * sigma_max;
        let in_range: Vec<usize> =
            (0..n).filter(|&i| svd.singular_values[i] > tol).collect();
        let sigma_min = in_range.iter().map(|&i| svd.singular_values[i]).fold(f64::INFINITY, f64::min);
        let bound = 1.0 / (1.0 + sigma_min * sigma_min / rho);
        let range_basis = DMatrix::from_fn(n, in_range.len(), |r, c| left[(r, in_range[c])]);
        let split = |e: &[f64]| {
            let e = DVector::from_column_slice(e);
            let inside = &range_basis * (range_basis.transpose() * &e);
            let outside = &e - &inside;
            (inside, outside)
        };
        let contraction =
            (DMatrix::identity(n, n) + &g * g.transpose() / rho).try_inverse().unwrap();

        let mut learner = boxed();
        learner.configure(cfg, n).unwrap();
        let mut u = vec![0.0; n];
        let mut e = plant_error(&g, &reference, &u);
        let e0 = norm(&e);
        for k in 0..20 {
            let predicted_by_lift = &contraction * DVector::from_column_slice(&e);
            let report = learner.update(sys.as_slice(), &e, &mut u, None).unwrap();
            let next = plant_error(&g, &reference, &u);
            let (now_in, now_out) = split(&e);
            let (next_in, next_out) = split(&next);
            prop_assert!(norm(&next) <= norm(&e) * (1.0 + 1e-12),
                "iteration {k}: {} > {}", norm(&next), norm(&e));
            prop_assert!((norm(&next) - predicted_by_lift.norm()).abs() <= 1e-9 * e0,
                "iteration {k}: measured {} vs lifted {}", norm(&next), predicted_by_lift.norm());
            // The learner's own model prediction is the plant's next error (exact model).
            let rms = norm(&next) / (n as f64).sqrt();
            prop_assert!((report.predicted_error_rms - rms).abs() <= 1e-9 * e0);
            prop_assert!((next_out - now_out).norm() <= 1e-9 * e0);
            prop_assert!(next_in.norm() <= bound * now_in.norm() + 1e-9 * e0,
                "iteration {k}: in-range part {} > {bound} × {}", next_in.norm(), now_in.norm());
            e = next;
        }
    }
}

/// Iteration-varying noise on the exact model (no repeating error, so all that remains is
/// noise): the error's mean square settles at σ_n²/N · Σ_i 2/(2 − a_i) with
/// a_i = qσ_i²/(qσ_i² + r) — between 1× and 2× the noise variance, lower for larger r — and
/// the correction's mean square at σ_n²/N · Σ_i a_i/((2 − a_i)σ_i²).
#[test]
fn iteration_varying_noise_settles_at_the_predicted_variance() {
    let n = 100;
    let sys = random_system(31, n, true);
    let g = lifted(&sys);
    let sigma = g.singular_values();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(32);
    let half_width = 1e-3;
    let noise_var = half_width * half_width / 3.0; // uniform on ±half_width
    let mut previous = 0.0;
    for rho in [1e-3, 1e-1, 10.0] {
        let a: Vec<f64> = sigma.iter().map(|s| s * s / (s * s + rho)).collect();
        let predicted_e = noise_var / n as f64 * a.iter().map(|a| 2.0 / (2.0 - a)).sum::<f64>();
        let predicted_u = noise_var / n as f64
            * a.iter()
                .zip(sigma.iter())
                .filter(|(_, s)| **s > 1e-9)
                .map(|(a, s)| a / ((2.0 - a) * s * s))
                .sum::<f64>();
        let mut learner = boxed();
        learner.configure(config(1.0, rho, 0.0), n).unwrap();
        let mut u = vec![0.0; n];
        let (mut sum_e, mut sum_u, mut count) = (0.0, 0.0, 0);
        for k in 0..600 {
            let clean = plant_error(&g, &vec![0.0; n], &u);
            let e: Vec<f64> = clean
                .iter()
                .map(|v| v + rng.random_range(-half_width..half_width))
                .collect();
            // Large r settles slowly (factor 1 − a per iteration); skip the transient.
            if k >= 200 {
                sum_e += norm(&e).powi(2) / n as f64;
                sum_u += norm(&u).powi(2) / n as f64;
                count += 1;
            }
            learner.update(sys.as_slice(), &e, &mut u, None).unwrap();
        }
        let measured_e = sum_e / count as f64;
        let measured_u = sum_u / count as f64;
        assert!(
            (measured_e / predicted_e - 1.0).abs() < 0.05,
            "r/q {rho}: error mean square {measured_e:e} vs predicted {predicted_e:e}"
        );
        // Measured 0.87–0.95 of the prediction: directions with a ≪ 1 carry most of the
        // correction's spread and mix over ~1/(2a) iterations, longer than the window.
        assert!(
            (measured_u / predicted_u - 1.0).abs() < 0.15,
            "r/q {rho}: correction mean square {measured_u:e} vs predicted {predicted_u:e}"
        );
        assert!(
            measured_u <= noise_var / rho,
            "r/q {rho}: r bounds the correction noise"
        );
        assert!(measured_e > noise_var * 0.95 && measured_e < 2.0 * noise_var);
        if previous > 0.0 {
            assert!(
                measured_e < previous,
                "r/q {rho}: larger r should pass less noise"
            );
        }
        previous = measured_e;
    }
}

// (c) ------------------------------------------------------------------------------------

fn is_monotone(norms: &[f64]) -> bool {
    norms.windows(2).all(|w| w[1] <= w[0] * (1.0 + 1e-12))
}

/// Orthonormal basis of range(G) (left singular vectors with σ > 1e-9 σ_max).
fn range_basis(g: &DMatrix<f64>) -> DMatrix<f64> {
    let svd = g.clone().svd(true, false);
    let left = svd.u.as_ref().unwrap();
    let tol = 1e-9 * svd.singular_values.max();
    let cols: Vec<usize> = (0..g.nrows())
        .filter(|&i| svd.singular_values[i] > tol)
        .collect();
    DMatrix::from_fn(g.nrows(), cols.len(), |r, c| left[(r, cols[c])])
}

/// 2-norm of the error's iteration map I − G_true (GᵀG + ρI)⁻¹Gᵀ restricted to range(G),
/// where learning acts (outside it, in samples the correction cannot reach, the map is the
/// identity). Below 1 the error's norm shrinks at every iteration whatever the error.
fn iteration_norm(g_true: &DMatrix<f64>, g: &DMatrix<f64>, basis: &DMatrix<f64>, rho: f64) -> f64 {
    let n = g.nrows();
    let m = g.transpose() * g + DMatrix::identity(n, n) * rho;
    let step = m.cholesky().unwrap().solve(&g.transpose());
    let map = DMatrix::identity(n, n) - g_true * step;
    (basis.transpose() * map * basis).singular_values().max()
}

/// The computed-torque test loop at N = 120, its lifted G and range(G).
fn mismatch_setup() -> (Vec<Sample>, DMatrix<f64>, DMatrix<f64>, Vec<f64>) {
    let n = 120;
    let model = computed_torque_loop(n, 1.0);
    let g = lifted(&model);
    let basis = range_basis(&g);
    // Relative degree 2: the first two samples are out of reach, the rest is reachable.
    assert_eq!(basis.ncols(), n - 2);
    (model, g, basis, smooth_error(n))
}

/// A gain error G_true = αG leaves the directions of G and scales each singular value's
/// factor to 1 − α σ²/(σ² + r/q): for 0 < α ≤ 2 that is within (−1, 1] for every r > 0, so
/// the learner converges monotonically however aggressively it is tuned; r only sets the
/// speed (smaller r, faster).
#[test]
fn gain_error_up_to_twice_converges_monotonically_for_any_r() {
    let (model, g, basis, reference) = mismatch_setup();
    for alpha in [0.5, 1.5] {
        let g_true = &g * alpha;
        let mut previous_ratio = 0.0;
        for rho in [1e-4, 1e-2, 1.0] {
            assert!(iteration_norm(&g_true, &g, &basis, rho) < 1.0);
            let norms = run(&model, &g_true, &reference, config(1.0, rho, 0.0), 20);
            assert!(is_monotone(&norms), "gain ×{alpha}, r/q {rho}: {norms:?}");
            let ratio = norms[20] / norms[0];
            assert!(ratio < 0.1, "gain ×{alpha}, r/q {rho}: only {ratio} in 20");
            // Larger r learns more slowly.
            assert!(ratio > previous_ratio, "gain ×{alpha}, r/q {rho}");
            previous_ratio = ratio;
        }
    }
}

/// For α > 2 the largest singular value's factor |1 − α σ²/(σ² + ρ)| exceeds 1 unless
/// ρ = r/q ≥ σ_max² (α/2 − 1): below that threshold the error grows, above it the learner
/// converges monotonically. The lifted iteration norm equals the closed form.
#[test]
fn gain_error_beyond_twice_needs_r_above_the_predicted_threshold() {
    let (model, g, basis, reference) = mismatch_setup();
    let sigma = g.singular_values();
    let sigma_max = sigma.max();
    for alpha in [2.5, 3.0] {
        let g_true = &g * alpha;
        let threshold = sigma_max * sigma_max * (alpha / 2.0 - 1.0);
        for (rho, converges) in [(0.5 * threshold, false), (1.2 * threshold, true)] {
            let predicted = sigma
                .iter()
                .filter(|&&s| s > 1e-9 * sigma_max)
                .map(|&s| (1.0 - alpha * s * s / (s * s + rho)).abs())
                .fold(0.0, f64::max);
            let lifted_norm = iteration_norm(&g_true, &g, &basis, rho);
            assert!(
                (lifted_norm - predicted).abs() < 1e-9,
                "{lifted_norm} vs {predicted}"
            );
            assert_eq!(lifted_norm < 1.0, converges, "gain ×{alpha}, r/q {rho}");
            let norms = run(&model, &g_true, &reference, config(1.0, rho, 0.0), 20);
            if converges {
                assert!(is_monotone(&norms), "gain ×{alpha}, r/q {rho}: {norms:?}");
                assert!(norms[20] < 0.25 * norms[0]);
            } else {
                assert!(norms[20] > norms[0], "gain ×{alpha}, r/q {rho}: {norms:?}");
            }
        }
    }
}

/// A dynamic mismatch: the true inertia is 2× or 2/3× the controller's (the controller's
/// inertia ×0.5 or ×1.5), which moves the closed-loop poles, not just the gain. The lifted
/// iteration norm stays below 1 for r/q from 1e-4 to 1, and the learner converges
/// monotonically at each.
#[test]
fn inertia_error_half_and_one_and_half_converges_monotonically() {
    let (model, g, basis, reference) = mismatch_setup();
    for ratio in [0.5, 1.5] {
        let g_true = lifted(&computed_torque_loop(reference.len(), ratio));
        // Same relative degree: the true loop reaches the same samples.
        assert!((&g_true - &basis * (basis.transpose() * &g_true)).norm() < 1e-12);
        for rho in [1e-4, 1e-2, 1.0] {
            assert!(iteration_norm(&g_true, &g, &basis, rho) < 1.0);
            let norms = run(&model, &g_true, &reference, config(1.0, rho, 0.0), 20);
            assert!(
                is_monotone(&norms),
                "inertia ×{ratio}, r/q {rho}: {norms:?}"
            );
            assert!(norms[20] < 0.1 * norms[0], "inertia ×{ratio}, r/q {rho}");
        }
    }
}

/// Controller inertia ×3: with r/q = 1e-4 the learner trusts the model too much and the
/// error grows; r/q = 1 brings the lifted norm below 1 and convergence is monotone again.
#[test]
fn inertia_error_three_times_needs_a_larger_r() {
    let (model, g, basis, reference) = mismatch_setup();
    let g_true = lifted(&computed_torque_loop(reference.len(), 3.0));
    assert!(iteration_norm(&g_true, &g, &basis, 1e-4) > 1.0);
    let norms = run(&model, &g_true, &reference, config(1.0, 1e-4, 0.0), 20);
    assert!(norms[20] > norms[0], "{norms:?}");
    assert!(iteration_norm(&g_true, &g, &basis, 1.0) < 1.0);
    let norms = run(&model, &g_true, &reference, config(1.0, 1.0, 0.0), 20);
    assert!(is_monotone(&norms), "{norms:?}");
    assert!(norms[20] < 0.1 * norms[0]);
}

// (d) ------------------------------------------------------------------------------------

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// With a limit, every sample of u_{k+1} is within ±limit; it is the unconstrained
    /// update clamped (projection), the clipped samples are counted, and the predicted error
    /// is that of the projected correction.
    #[test]
    fn projection_never_exceeds_the_limit(
        seed in 0u64..1_000_000, n in 10usize..100, limit in 0.05f64..1.0,
        error_scale in 0.1f64..10.0, feedthrough in proptest::bool::ANY,
        log_r in -3.0f64..0.0, s in 0.0f64..0.1,
    ) {
        let sys = random_system(seed, n, feedthrough);
        let free_cfg = config(1.0, 10f64.powf(log_r), s);
        let bounded_cfg = NormOptimalConfig { correction_limit: Some(limit), ..free_cfg };
        let e = random_vector(seed + 1, n, error_scale);
        // Some of u_k may start outside the bound (a lowered limit): they are brought in.
        let u0 = random_vector(seed + 2, n, 1.5 * limit);

        let mut free = boxed();
        free.configure(free_cfg, n).unwrap();
        let mut u_free = u0.clone();
        free.update(sys.as_slice(), &e, &mut u_free, None).unwrap();

        let mut bounded = boxed();
        bounded.configure(bounded_cfg, n).unwrap();
        let mut u = u0.clone();
        let mut predicted = vec![0.0; n];
        let report = bounded.update(sys.as_slice(), &e, &mut u, Some(&mut predicted)).unwrap();

        let mut outside = 0;
        for t in 0..n {
            prop_assert!(u[t].abs() <= limit, "sample {t}: {} > {limit}", u[t]);
            let clamped = u_free[t].clamp(-limit, limit);
            if clamped == u_free[t] {
                prop_assert_eq!(u[t], u_free[t]);
            } else {
                outside += 1;
                prop_assert!((u[t] - clamped).abs() <= 4.0 * f64::EPSILON * limit);
            }
        }
        prop_assert_eq!(report.clipped_samples, outside);
        let g = lifted(&sys);
        let change = DVector::from_column_slice(&u) - DVector::from_column_slice(&u0);
        let expected = DVector::from_column_slice(&e) - &g * change;
        let diff = (expected - DVector::from_column_slice(&predicted)).norm();
        prop_assert!(diff <= 1e-10 * norm(&e), "predicted error off by {diff:e}");
    }
}

// Current-cycle form ---------------------------------------------------------------------

/// Applying the gains online, Δ_t = v_t − k_t·z_t with z the state the changes themselves
/// drive (exact model, no disturbance), reproduces the feedforward update's change.
#[test]
fn feedback_form_reproduces_the_feedforward_change_on_the_exact_model() {
    let n = 150;
    let sys = random_system(11, n, true);
    let e = random_vector(12, n, 1.0);
    let u0 = random_vector(13, n, 0.3);
    let mut learner = boxed();
    learner.configure(config(1.0, 1e-2, 1e-3), n).unwrap();
    let mut u = u0.clone();
    learner.update(sys.as_slice(), &e, &mut u, None).unwrap();
    let mut z = Vector3::zeros();
    for t in 0..n {
        let change = learner.feedback_change(t, &[z[0], z[1], z[2]]).unwrap();
        let expected = learner.last_change()[t];
        assert!(
            (change - expected).abs() <= 1e-12 * expected.abs().max(1.0),
            "sample {t}: {change} vs {expected}"
        );
        assert!((u0[t] + change - u[t]).abs() <= 1e-12);
        let m = &sys[t];
        z = Matrix3::from_fn(|r, c| m.a[r][c]) * z + Vector3::from_column_slice(&m.b) * change;
    }
    assert_eq!(learner.feedback_change(n, &[0.0; NX]), None);
    assert_eq!(learner.gain(n), None);
    assert_eq!(learner.feedforward(n), None);

    // compute_gains alone gives the same gains and leaves the correction to the caller.
    let mut gains_only = boxed();
    gains_only.configure(config(1.0, 1e-2, 1e-3), n).unwrap();
    gains_only.compute_gains(sys.as_slice(), &e, &u0).unwrap();
    for t in 0..n {
        assert_eq!(gains_only.gain(t), learner.gain(t));
        assert_eq!(gains_only.feedforward(t), learner.feedforward(t));
    }
}

// Errors ---------------------------------------------------------------------------------

#[test]
fn invalid_configuration_names_the_field() {
    let bad = [
        (config(0.0, 1e-2, 0.0), "error_weight"),
        (config(f64::NAN, 1e-2, 0.0), "error_weight"),
        (config(1.0, 0.0, 0.0), "change_weight"),
        (config(1.0, f64::INFINITY, 0.0), "change_weight"),
        (config(1.0, 1e-2, -1.0), "effort_weight"),
        (
            NormOptimalConfig {
                correction_limit: Some(0.0),
                ..NormOptimalConfig::DEFAULT
            },
            "correction_limit",
        ),
        (
            NormOptimalConfig {
                correction_limit: Some(f64::NAN),
                ..NormOptimalConfig::DEFAULT
            },
            "correction_limit",
        ),
    ];
    let mut learner = boxed();
    for (cfg, field) in bad {
        match learner.configure(cfg, 10) {
            Err(IlcError::InvalidParameter { name, .. }) => assert_eq!(name, field),
            other => panic!("{cfg:?}: {other:?}"),
        }
    }
    for samples in [0, CAP + 1] {
        assert_eq!(
            learner.configure(NormOptimalConfig::DEFAULT, samples),
            Err(IlcError::CycleLength {
                requested: samples,
                capacity: CAP
            })
        );
    }
    NormOptimalConfig::DEFAULT.validate().unwrap();
}

#[test]
fn unconfigured_and_wrong_lengths_are_refused() {
    let model = computed_torque_loop(1, 1.0)[0];
    let mut learner = STATIC_LEARNER.clone();
    assert_eq!(learner.cycle_samples(), 0);
    let mut u = [0.0; 8];
    assert_eq!(
        learner.update(&model, &[0.0; 8], &mut u, None),
        Err(IlcError::NotConfigured)
    );
    learner.configure(NormOptimalConfig::DEFAULT, 8).unwrap();
    assert_eq!(
        learner.update(&model, &[0.0; 7], &mut u, None),
        Err(IlcError::LengthMismatch {
            expected: 8,
            got: 7
        })
    );
    assert_eq!(
        learner.update(&model, &[0.0; 8], &mut [0.0; 9], None),
        Err(IlcError::LengthMismatch {
            expected: 8,
            got: 9
        })
    );
    assert_eq!(
        learner.update(&model, &[0.0; 8], &mut u, Some(&mut [0.0; 3])),
        Err(IlcError::LengthMismatch {
            expected: 8,
            got: 3
        })
    );
    // A time-invariant model (one LtvSample) is a system too.
    let e = [0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0];
    let report = learner.update(&model, &e, &mut u, None).unwrap();
    assert!(report.change_rms > 0.0);
    assert!(report.predicted_error_rms < report.error_rms);
}

/// A model that answers the backward pass but fails in the forward pass at one sample.
struct FailsOnSecondVisit {
    inner: Vec<Sample>,
    fail_at: usize,
    visits: core::cell::Cell<u32>,
}

impl LtvSystem<NX> for FailsOnSecondVisit {
    fn sample(&self, t: usize) -> Option<Sample> {
        if t == self.fail_at {
            self.visits.set(self.visits.get() + 1);
            if self.visits.get() > 1 {
                return None;
            }
        }
        self.inner.get(t).copied()
    }
}

#[test]
fn failures_leave_the_correction_unchanged() {
    let n = 60;
    let sys = random_system(21, n, false);
    let e = random_vector(22, n, 1.0);
    let u0 = random_vector(23, n, 0.3);
    let mut learner = boxed();
    learner.configure(NormOptimalConfig::DEFAULT, n).unwrap();

    // Model too short: the backward pass starts at the last sample.
    let mut u = u0.clone();
    assert_eq!(
        learner.update(&sys[..n - 5], &e, &mut u, None),
        Err(IlcError::ModelUnavailable { sample: n - 1 })
    );
    assert_eq!(u, u0);

    // Model fails only in the forward pass, after 30 samples were computed.
    let flaky = FailsOnSecondVisit {
        inner: sys.clone(),
        fail_at: 30,
        visits: core::cell::Cell::new(0),
    };
    assert_eq!(
        learner.update(&flaky, &e, &mut u, None),
        Err(IlcError::ModelUnavailable { sample: 30 })
    );
    assert_eq!(u, u0);

    // Non-finite error, correction or model.
    let mut e_nan = e.clone();
    e_nan[7] = f64::NAN;
    assert_eq!(
        learner.update(sys.as_slice(), &e_nan, &mut u, None),
        Err(IlcError::NonFiniteUpdate { sample: 7 })
    );
    assert_eq!(u, u0);
    let mut u_inf = u0.clone();
    u_inf[40] = f64::INFINITY;
    let before = u_inf.clone();
    assert_eq!(
        learner.update(sys.as_slice(), &e, &mut u_inf, None),
        Err(IlcError::NonFiniteUpdate { sample: 40 })
    );
    assert_eq!(u_inf, before);
    let mut sys_nan = sys.clone();
    sys_nan[12].a[1][2] = f64::NAN;
    assert_eq!(
        learner.update(sys_nan.as_slice(), &e, &mut u, None),
        Err(IlcError::NonFiniteUpdate { sample: 12 })
    );
    assert_eq!(u, u0);
    // Errors so large that the costate overflows.
    let e_huge = vec![f64::MAX / 2.0; n];
    let result = learner.update(sys.as_slice(), &e_huge, &mut u, None);
    assert!(
        matches!(result, Err(IlcError::NonFiniteUpdate { .. })),
        "{result:?}"
    );
    assert_eq!(u, u0);

    for err in [
        IlcError::ModelUnavailable { sample: 30 },
        IlcError::NonFiniteUpdate { sample: 7 },
    ] {
        let text = err.to_string();
        assert!(
            text.contains("sample") && text.contains("unchanged"),
            "{text}"
        );
    }
}

// Memory and construction ----------------------------------------------------------------

/// Gains (NX f64), feedforward and change (1 f64 each) per sample, plus a few words.
#[test]
fn memory_is_n_times_nx_plus_two_doubles() {
    for (samples, size) in [
        (3000, size_of::<NormOptimal<3000, 3>>()),
        (16_384, size_of::<NormOptimal<16_384, 3>>()),
    ] {
        let buffers = 8 * samples * (NX + 2);
        println!("NormOptimal<{samples}, 3>: {size} bytes ({buffers} in per-sample buffers)");
        assert!(size >= buffers && size <= buffers + 64, "{samples}: {size}");
    }
}

/// The 16 384-sample learner (655 KB) is built on the heap and updated in a thread with a
/// 64 KiB stack: neither construction nor the update passes it through the stack.
#[test]
fn large_learner_never_touches_the_stack() {
    const BIG: usize = 16_384;
    let handle = std::thread::Builder::new()
        .stack_size(64 * 1024)
        .spawn(|| {
            let mut slot = Box::<NormOptimal<BIG, NX>>::new_uninit();
            NormOptimal::init_in_place(&mut slot);
            // SAFETY: init_in_place initialised every field.
            let mut learner = unsafe { slot.assume_init() };
            learner.configure(NormOptimalConfig::DEFAULT, BIG).unwrap();
            let model = computed_torque_loop(1, 1.0)[0];
            let e = smooth_error(BIG);
            let mut u = vec![0.0; BIG];
            let report = learner.update(&model, &e, &mut u, None).unwrap();
            (report.error_rms, report.predicted_error_rms)
        })
        .unwrap();
    let (before, predicted) = handle.join().unwrap();
    assert!(predicted < 0.5 * before, "{predicted} vs {before}");
}
