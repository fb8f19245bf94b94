//! An independent formulation of the four-bar, used as the reference in the tests.
//!
//! Nothing here calls the crate's kinematics or dynamics. The mechanism is three free planar
//! bodies (9 coordinates: centre of mass x, y and absolute angle φ of each link) tied by 8
//! holonomic constraints (pins at O, B, P, C) plus a driving constraint φ1 = θ1(t). Positions
//! come from Newton's method on the loop closure, velocities and accelerations from the
//! constraint Jacobian, and the actuator torque from the Lagrange multipliers of
//! M q̈ = Φ_qᵀ λ + τ e_φ1, solved by LU (nalgebra).
#![allow(dead_code)]

use fourbar_core::RobotParams;
use nalgebra::{SMatrix, SVector};

type M9 = SMatrix<f64, 9, 9>;
type V9 = SVector<f64, 9>;

fn e(a: f64) -> [f64; 2] {
    [a.cos(), a.sin()]
}

fn eperp(a: f64) -> [f64; 2] {
    [-a.sin(), a.cos()]
}

/// Absolute angles (φ2, φ3) solving d1 e(θ1) + d2 e(φ2) = P + d3 e(φ3) by Newton's method
/// from `guess`. Panics if it does not converge (the test then fails).
pub fn solve_angles(p: &RobotParams, theta1: f64, guess: [f64; 2]) -> [f64; 2] {
    let residual = |phi2: f64, phi3: f64| {
        [
            p.d1_m * theta1.cos() + p.d2_m * phi2.cos() + p.l_m - p.d3_m * phi3.cos(),
            p.d1_m * theta1.sin() + p.d2_m * phi2.sin() - p.d3_m * phi3.sin(),
        ]
    };
    let [mut phi2, mut phi3] = guess;
    let mut polish = 0;
    for _ in 0..100 {
        let r = residual(phi2, phi3);
        // Jacobian wrt (φ2, φ3).
        let j = [
            [-p.d2_m * phi2.sin(), p.d3_m * phi3.sin()],
            [p.d2_m * phi2.cos(), -p.d3_m * phi3.cos()],
        ];
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        let dphi2 = (j[1][1] * r[0] - j[0][1] * r[1]) / det;
        let dphi3 = (-j[1][0] * r[0] + j[0][0] * r[1]) / det;
        phi2 -= dphi2;
        phi3 -= dphi3;
        // Quadratic convergence: once the step is tiny, a few more reach round-off.
        if dphi2.abs() + dphi3.abs() < 1e-10 {
            polish += 1;
            if polish == 3 {
                let r = residual(phi2, phi3);
                assert!(r[0].abs() + r[1].abs() < 1e-15, "Newton residual {r:?}");
                return [phi2, phi3];
            }
        }
    }
    panic!("Newton did not converge at theta1 = {theta1}");
}

/// (φ2, φ3) at θ1 = 0 for the up assembly (C above the ground line), by the law of cosines
/// on the triangle B P C with |B − P| = l + d1. Mirror (negate) for the down assembly.
pub fn angles_at_zero_up(p: &RobotParams) -> [f64; 2] {
    let rho = p.l_m + p.d1_m;
    // Angle at P between P→B (+x) and P→C.
    let alpha = ((p.d3_m * p.d3_m + rho * rho - p.d2_m * p.d2_m) / (2.0 * p.d3_m * rho)).acos();
    let phi3 = alpha;
    let c = [-p.l_m + p.d3_m * phi3.cos(), p.d3_m * phi3.sin()];
    let phi2 = (c[1] - 0.0).atan2(c[0] - p.d1_m);
    [phi2, phi3]
}

/// Result of the independent inverse dynamics at one state.
#[derive(Clone, Copy, Debug)]
pub struct Reference {
    /// Absolute angle of link 2, rad.
    pub phi2: f64,
    /// Absolute angle of link 3, rad.
    pub phi3: f64,
    /// dφ2/dt, dφ3/dt.
    pub phi2d: f64,
    /// dφ3/dt.
    pub phi3d: f64,
    /// Actuator torque on link 1 (no friction, no rotor), N·m.
    pub tau: f64,
    /// Kinetic energy ½ q̇ᵀ M q̇, J.
    pub kinetic: f64,
}

/// Inverse dynamics of the 9-coordinate constrained system at (θ1, θ̇1, θ̈1) with absolute
/// angles `angles` = (φ2, φ3) already solved.
pub fn inverse_dynamics(
    p: &RobotParams,
    theta1: f64,
    theta1d: f64,
    theta1dd: f64,
    angles: [f64; 2],
) -> Reference {
    let [phi2, phi3] = angles;
    let phi = [theta1, phi2, phi3];
    // Constraint rows: each is Σ over (coordinate, coefficient) of linear terms plus
    // Σ sgn·L·e(φ_body) (x or y component). Written out as the Jacobian directly.
    // Coordinates: 0 x1, 1 y1, 2 φ1, 3 x2, 4 y2, 5 φ2, 6 x3, 7 y3, 8 φ3.
    // Each constraint pair (x row, y row): linear part on centres, and angle terms
    // (body, signed length) meaning + sgnL·e(φ_body).
    struct Pair {
        lin: [(usize, f64); 2],
        ang: [(usize, f64); 2],
    }
    let pairs = [
        // c1 − Lc1 e(φ1) = 0
        Pair {
            lin: [(0, 1.0), (0, 0.0)],
            ang: [(0, -p.lc1_m), (0, 0.0)],
        },
        // c2 − Lc2 e(φ2) − c1 − (d1 − Lc1) e(φ1) = 0
        Pair {
            lin: [(1, 1.0), (0, -1.0)],
            ang: [(1, -p.lc2_m), (0, -(p.d1_m - p.lc1_m))],
        },
        // c3 − Lc3 e(φ3) − P = 0
        Pair {
            lin: [(2, 1.0), (2, 0.0)],
            ang: [(2, -p.lc3_m), (2, 0.0)],
        },
        // c2 + (d2 − Lc2) e(φ2) − c3 − (d3 − Lc3) e(φ3) = 0
        Pair {
            lin: [(1, 1.0), (2, -1.0)],
            ang: [(1, p.d2_m - p.lc2_m), (2, -(p.d3_m - p.lc3_m))],
        },
    ];
    let mut jac = M9::zeros(); // rows 0..8 constraints, row 8 driving
    let mut gamma_coef = [[0.0f64; 3]; 8]; // per row, coefficient of φ̇_b² (times e component)
    for (k, pair) in pairs.iter().enumerate() {
        for comp in 0..2 {
            let row = 2 * k + comp;
            for &(body, coef) in &pair.lin {
                jac[(row, 3 * body + comp)] += coef;
            }
            for &(body, sl) in &pair.ang {
                jac[(row, 3 * body + 2)] += sl * eperp(phi[body])[comp];
                gamma_coef[row][body] += sl * e(phi[body])[comp];
            }
        }
    }
    jac[(8, 2)] = 1.0;
    // Velocities: Φ_q q̇ = [0; θ̇1].
    let mut rhs = V9::zeros();
    rhs[8] = theta1d;
    let lu = jac.lu();
    let qd = lu.solve(&rhs).expect("constraint Jacobian singular");
    let phid = [qd[2], qd[5], qd[8]];
    // Accelerations: Φ_q q̈ = γ, γ_row = Σ sgnL e(φ_b) φ̇_b²; driving row θ̈1.
    let mut g = V9::zeros();
    for row in 0..8 {
        g[row] = (0..3).map(|b| gamma_coef[row][b] * phid[b] * phid[b]).sum();
    }
    g[8] = theta1dd;
    let qdd = lu.solve(&g).expect("constraint Jacobian singular");
    let mass = V9::from_column_slice(&[
        p.m1_kg, p.m1_kg, p.i1_kgm2, p.m2_kg, p.m2_kg, p.i2_kgm2, p.m3_kg, p.m3_kg, p.i3_kgm2,
    ]);
    // M q̈ = Φ_qᵀ λ + τ e_φ1  →  [Φ_qᵀ(8 cols) | e_φ1] [λ; τ] = M q̈.
    let mut a = M9::zeros();
    for r in 0..9 {
        for c in 0..8 {
            a[(r, c)] = jac[(c, r)];
        }
    }
    a[(2, 8)] = 1.0;
    let mq = mass.component_mul(&qdd);
    let sol = a.lu().solve(&mq).expect("multiplier system singular");
    let kinetic = 0.5 * qd.dot(&mass.component_mul(&qd));
    Reference {
        phi2,
        phi3,
        phi2d: phid[1],
        phi3d: phid[2],
        tau: sol[8],
        kinetic,
    }
}

/// Wraps an angle to (−π, π].
pub fn wrap(a: f64) -> f64 {
    let w = a.rem_euclid(2.0 * std::f64::consts::PI);
    if w > std::f64::consts::PI {
        w - 2.0 * std::f64::consts::PI
    } else {
        w
    }
}
