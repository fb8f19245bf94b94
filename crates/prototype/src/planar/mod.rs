//! The general planar closed-chain model of a one-degree-of-freedom mechanism, built from a
//! [`Description`](crate::description::Description) and evaluated without allocation in bounded time.
//!
//! # Formulation
//!
//! Fixed joints merge links into rigid bodies (thesis 3.1: a subassembly is one rigid body).
//! The movable joints form a tree rooted at the ground; body `k` is the child of joint `k`, and
//! parents come before children. Joint coordinates `q` are the file's own joint positions.
//! With every position taken at the file's configuration (all `q = 0`), a revolute joint is a
//! rotation by `s·q` (s = ±1, the sign of its axis along the plane normal) about a fixed
//! reference point `c⁰`, a prismatic joint a translation by `q` along a reference direction
//! `u⁰`; a body's pose is the product of the joint motions from the root (product of
//! exponentials), so a body point `x⁰` moves to `x = R(φ_b)·x⁰ + t_b`.
//!
//! Each loop closure is a pin: point `x₁` of one body coincides with point `x₂` of another,
//! `g(q) = x₁(q) − x₂(q) = 0` (two equations). With `q = (θ1, q_d)` split into the input and the
//! dependent joints, Newton solves `g(θ1, q_d) = 0` for `q_d`, and with `G = ∂g/∂q =
//! [G_i G_d]` (thesis eq 2.57–2.60):
//!
//! - velocities `q̇ = S·θ̇1`, `S = [1; −G_d⁻¹ G_i]` (eq 2.61);
//! - accelerations `q̈ = S·θ̈1 + Ṡ·θ̇1`, where `Ṡ·θ̇1² = −G_d⁻¹ γ` and `γ` is the relative
//!   acceleration of the closure points at `q̇ = S·θ̇1`, `q̈ = 0` (the velocity-product part of
//!   `d²g/dt²`);
//! - the Lagrange–d'Alembert projection (eq 2.62–2.64 as corrected in docs/model.md):
//!   `τ1 = Σ_b [m_b v_b·a_b + I_b ω_b α_b] / θ̇1`, i.e. `M̄ = Σ_b m_b |v̂_b|² + I_b ω̂_b²` and
//!   `F̄ = θ̇1² Σ_b m_b v̂_b·â_b + I_b ω̂_b α̂_b`, with `v̂, ω̂` the centre-of-mass velocities per
//!   unit `θ̇1` (columns of `J·S`) and `â, α̂` the accelerations at unit `θ̇1`, `θ̈1 = 0`
//!   (`J·Ṡ + J̇·S`). This is `Sᵀ M S` and `Sᵀ (M Ṡ + C S) θ̇1²` without forming `M`.
//!
//! Body velocities and accelerations are propagated root to leaf (the recursion of a tree,
//! with the Coriolis term `2 ω × u q̇` for a prismatic joint on a rotating body).
//!
//! # Bounded evaluation on the right branch
//!
//! At build time the chain is assembled at the file's configuration and followed by
//! predictor–corrector continuation over the input's whole range (a full turn for a continuous
//! joint), storing the dependent coordinates and their slopes `S` at [`TABLE_NODES`] + 1 nodes.
//! An evaluation takes its Newton start from the cubic Hermite interpolant of that table (its
//! error is O(h⁴) with h = 2π/256), so Newton converges in one or two steps to the solution on the
//! branch of the file's configuration, whatever the previous call was; the iteration count is
//! capped ([`MAX_NEWTON`]). Build-time continuation refuses ranges where the chain cannot close
//! or meets a parallel singularity, so no evaluation inside the range can fail for those
//! reasons.

// The recursions walk parallel per-body arrays (poses, velocities, joint values) by index.
#![allow(clippy::needless_range_loop)]

use std::f64::consts::TAU;

use fourbar_core::{Model, ModelError, Reduced};
use nalgebra::{SMatrix, SVector, Vector2, Vector3};

use crate::error::ErrorKind;

mod build;

/// Most movable joints (= moving rigid bodies after merging) a model can have.
pub const MAX_JOINTS: usize = 5;
/// Most loop closures a model can have.
pub const MAX_LOOPS: usize = 2;
/// Most dependent coordinates: two per loop.
const MAX_DEP: usize = 2 * MAX_LOOPS;
/// Intervals of the continuation table over the input range.
pub const TABLE_NODES: usize = 256;
/// Continuation substeps per table interval at build time.
const SUBSTEPS: usize = 2;
/// Cap on Newton iterations in one evaluation (plus one polishing step).
pub const MAX_NEWTON: usize = 8;
/// Tolerance on joint axes being parallel to the plane normal (sine of the angle): CAD
/// exports round rotations.
const AXIS_TOL: f64 = 1e-6;
const GROUND: usize = usize::MAX;

type V2 = Vector2<f64>;
type Dep = SVector<f64, MAX_DEP>;
type DepMat = SMatrix<f64, MAX_DEP, MAX_DEP>;
type Jac = SMatrix<f64, MAX_DEP, MAX_JOINTS>;
type Q = [f64; MAX_JOINTS];

/// 90° rotation in the plane (ω × r for ω along the normal).
#[inline]
fn perp(v: V2) -> V2 {
    V2::new(-v.y, v.x)
}

#[inline]
fn rotate(c: f64, s: f64, v: V2) -> V2 {
    V2::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

/// One movable joint and the rigid body it carries, projected on the plane.
#[derive(Clone, Copy, Debug, Default)]
struct Body {
    prismatic: bool,
    /// +1 if the revolute axis points along the plane normal, −1 against.
    sign: f64,
    /// Parent body, or [`GROUND`].
    parent: usize,
    /// Revolute: a point of the axis; prismatic: unit direction. Reference configuration.
    axis0: V2,
    /// Bit `j` set when joint `j` lies on the path from the ground to this body.
    ancestors: u32,
    mass_kg: f64,
    /// Angle of the body's own frame x axis in the plane at the reference configuration.
    angle0_rad: f64,
    com0_m: V2,
    /// Inertia about the centre of mass, about the plane normal.
    inertia_kgm2: f64,
    damping: f64,
    friction: f64,
    armature: f64,
}

#[derive(Clone, Copy, Debug, Default)]
struct Closure {
    body1: usize,
    p1: V2,
    body2: usize,
    p2: V2,
}

/// Poses of all bodies at one `q`.
#[derive(Clone, Copy, Debug)]
struct Frames {
    cos: Q,
    sin: Q,
    /// Image of the world origin (translation part of the pose).
    t: [V2; MAX_JOINTS],
    /// Current axis point (revolute) or direction (prismatic) of each joint.
    axis: [V2; MAX_JOINTS],
}

/// Velocities (ω, velocity of the point `t`) or accelerations (α, acceleration of `t`).
#[derive(Clone, Copy, Debug)]
struct Motion {
    w: Q,
    v: [V2; MAX_JOINTS],
}

const EMPTY_FRAMES: Frames = Frames {
    cos: [1.0; MAX_JOINTS],
    sin: [0.0; MAX_JOINTS],
    t: [V2::new(0.0, 0.0); MAX_JOINTS],
    axis: [V2::new(0.0, 0.0); MAX_JOINTS],
};

const ZERO_MOTION: Motion = Motion {
    w: [0.0; MAX_JOINTS],
    v: [V2::new(0.0, 0.0); MAX_JOINTS],
};

/// The result of a closure solve.
#[derive(Clone, Copy, Debug)]
struct Solved {
    frames: Frames,
    jac: Jac,
    residual_m: f64,
    iterations: u32,
}

/// The input joint's range.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum InputRange {
    /// A continuous revolute input: every angle, periodic with 2π.
    FullTurn,
    /// Limits from the file (rad, or m for a prismatic input).
    Limited {
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
}

/// Everything one evaluation computes, for logs and tests.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Evaluation {
    /// Reduced dynamics at the input joint, link side.
    pub reduced: Reduced,
    /// Joint positions (rad or m), model order ([`PlanarModel::joint_name`]); entries past
    /// [`PlanarModel::joint_count`] are 0. Dependent revolute angles may differ by 2π from a
    /// previous call.
    pub positions: [f64; MAX_JOINTS],
    /// dq_j/dθ1, the columns of S (eq 2.61).
    pub velocity_ratios: [f64; MAX_JOINTS],
    /// d²q_j/dθ1² (so that q̈ = S θ̈1 + this · θ̇1²).
    pub acceleration_ratios: [f64; MAX_JOINTS],
    /// Largest closure residual after Newton, m.
    pub closure_residual_m: f64,
    /// Newton iterations used.
    pub newton_iterations: u32,
}

/// A drawing of the mechanism at one state ([`PlanarModel::skeleton`]), plane coordinates, m.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Skeleton {
    /// Link segments (from, to).
    pub segments: Vec<[[f64; 2]; 2]>,
    /// Revolute joint axes.
    pub pivots: Vec<[f64; 2]>,
    /// Prismatic bodies (sliders), at the point they carry.
    pub sliders: Vec<[f64; 2]>,
    /// The input joint and the first point its body carries.
    pub input: [[f64; 2]; 2],
}

/// A planar one-degree-of-freedom closed chain built from a mechanism file.
///
/// Implements [`fourbar_core::Model`]; `Clone + Send + Sync`, no interior mutability, so one
/// model can serve a controller and a plant at once.
#[derive(Clone, Debug)]
pub struct PlanarModel {
    n: usize,
    bodies: [Body; MAX_JOINTS],
    n_loops: usize,
    closures: [Closure; MAX_LOOPS],
    input: usize,
    n_dep: usize,
    dep: [usize; MAX_DEP],
    names: Vec<String>,
    body_names: Vec<String>,
    range: InputRange,
    /// Table start and node spacing over the input coordinate.
    table_lo: f64,
    table_h: f64,
    table_q: Vec<Dep>,
    table_s: Vec<Dep>,
    reference: Q,
    tol_m: f64,
    ratio: f64,
    normal: Vector3<f64>,
    min_conditioning: f64,
    coulomb_smoothing_rad_s: f64,
}

/// |det A| / Π‖columns‖ of the dependent Jacobian: 1 for orthogonal columns, 0 at a parallel
/// singularity; independent of units and scale. Signed by det.
fn conditioning(a: &DepMat, n_dep: usize) -> f64 {
    let mut scale = 1.0;
    for i in 0..n_dep {
        scale *= a.column(i).norm();
    }
    if scale == 0.0 {
        return 0.0;
    }
    a.determinant() / scale
}

impl PlanarModel {
    /// The Coulomb friction per unit torque at input rate `input_rate`: the same law as
    /// fourbar-core's `FourBarModel`, sign(θ̇1) with sign(0) = 0, or tanh(θ̇1 / smoothing) when
    /// a smoothing speed is set.
    fn coulomb_direction(&self, input_rate: f64) -> f64 {
        if self.coulomb_smoothing_rad_s > 0.0 {
            (input_rate / self.coulomb_smoothing_rad_s).tanh()
        } else if input_rate > 0.0 {
            1.0
        } else if input_rate < 0.0 {
            -1.0
        } else {
            0.0
        }
    }

    fn cond_of(&self, jac: &Jac) -> f64 {
        if self.n_dep == 0 {
            return 1.0;
        }
        conditioning(&self.dep_matrix(jac), self.n_dep)
    }

    /// Body poses at `q` (product of exponentials, root to leaf).
    #[inline]
    fn frames(&self, q: &Q) -> Frames {
        let mut fr = EMPTY_FRAMES;
        self.frames_into(q, &mut fr);
        fr
    }

    /// As [`Self::frames`], written in place (the evaluation path avoids copying the poses).
    #[inline]
    fn frames_into(&self, q: &Q, fr: &mut Frames) {
        let mut phi: Q = [0.0; MAX_JOINTS];
        for k in 0..self.n {
            let b = &self.bodies[k];
            let (pphi, pc, ps, pt) = match b.parent {
                GROUND => (0.0, 1.0, 0.0, V2::zeros()),
                p => (phi[p], fr.cos[p], fr.sin[p], fr.t[p]),
            };
            if b.prismatic {
                let d = rotate(pc, ps, b.axis0);
                phi[k] = pphi;
                fr.cos[k] = pc;
                fr.sin[k] = ps;
                fr.t[k] = pt + d * q[k];
                fr.axis[k] = d;
            } else {
                let c = rotate(pc, ps, b.axis0) + pt;
                phi[k] = pphi + b.sign * q[k];
                let (s, co) = phi[k].sin_cos();
                fr.cos[k] = co;
                fr.sin[k] = s;
                fr.t[k] = c - rotate(co, s, b.axis0);
                fr.axis[k] = c;
            }
        }
    }

    #[inline]
    fn point(fr: &Frames, body: usize, p0: V2) -> V2 {
        match body {
            GROUND => p0,
            b => rotate(fr.cos[b], fr.sin[b], p0) + fr.t[b],
        }
    }

    /// ∂x/∂q_j of a point `x` (current position) on `body`, accumulated into `jac` rows
    /// `row, row+1` with `sign`.
    #[inline]
    fn point_jacobian(
        &self,
        fr: &Frames,
        body: usize,
        x: V2,
        sign: f64,
        row: usize,
        jac: &mut Jac,
    ) {
        if body == GROUND {
            return;
        }
        let mask = self.bodies[body].ancestors;
        for j in 0..self.n {
            if mask & (1 << j) == 0 {
                continue;
            }
            let b = &self.bodies[j];
            let col = if b.prismatic {
                fr.axis[j]
            } else {
                perp(x - fr.axis[j]) * b.sign
            };
            jac[(row, j)] += sign * col.x;
            jac[(row + 1, j)] += sign * col.y;
        }
    }

    /// Closure residuals g(q) (eq 2.54–2.56 in general form) and their Jacobian G = ∂g/∂q.
    #[inline]
    fn closure(&self, fr: &Frames) -> (Dep, Jac) {
        let mut jac = Jac::zeros();
        let g = self.closure_into(fr, &mut jac);
        (g, jac)
    }

    /// As [`Self::closure`], the Jacobian written in place.
    #[inline]
    fn closure_into(&self, fr: &Frames, jac: &mut Jac) -> Dep {
        let mut g = Dep::zeros();
        jac.fill(0.0);
        for (c, cl) in self.closures[..self.n_loops].iter().enumerate() {
            let x1 = Self::point(fr, cl.body1, cl.p1);
            let x2 = Self::point(fr, cl.body2, cl.p2);
            let d = x1 - x2;
            g[2 * c] = d.x;
            g[2 * c + 1] = d.y;
            self.point_jacobian(fr, cl.body1, x1, 1.0, 2 * c, jac);
            self.point_jacobian(fr, cl.body2, x2, -1.0, 2 * c, jac);
        }
        g
    }

    /// G_d padded with the identity to a fixed 4×4, so that one stack matrix serves every size
    /// (block-diagonal: its determinant and inverse are those of G_d).
    #[inline]
    fn dep_matrix(&self, jac: &Jac) -> DepMat {
        let mut a = DepMat::identity();
        for i in 0..self.n_dep {
            for r in 0..MAX_DEP {
                a[(r, i)] = jac[(r, self.dep[i])];
            }
        }
        a
    }

    /// G_d⁻¹, padded like [`Self::dep_matrix`]; `None` if G_d is singular. One loop (the
    /// common case) takes the closed-form 2×2 inverse; two loops nalgebra's 4×4 inverse. The
    /// inverse is formed once per Jacobian and applied to every right-hand side (Newton step,
    /// S, Ṡ θ̇1) as a matrix–vector product.
    #[inline]
    fn dep_inverse(&self, jac: &Jac) -> Option<DepMat> {
        match self.n_dep {
            0 => Some(DepMat::identity()),
            2 => {
                let (i, j) = (self.dep[0], self.dep[1]);
                let (a, b, c, d) = (jac[(0, i)], jac[(0, j)], jac[(1, i)], jac[(1, j)]);
                let det = a * d - b * c;
                if det == 0.0 || !det.is_finite() {
                    return None;
                }
                let k = 1.0 / det;
                let mut inv = DepMat::identity();
                inv[(0, 0)] = d * k;
                inv[(0, 1)] = -b * k;
                inv[(1, 0)] = -c * k;
                inv[(1, 1)] = a * k;
                Some(inv)
            }
            _ => self.dep_matrix(jac).try_inverse(),
        }
    }

    /// S = dq/dθ1 (eq 2.61): 1 at the input, −G_d⁻¹ G_i at the dependent joints.
    #[inline]
    fn slopes(&self, jac: &Jac) -> Option<Q> {
        let mut s: Q = [0.0; MAX_JOINTS];
        s[self.input] = 1.0;
        if self.n_dep > 0 {
            let rhs = -jac.column(self.input).into_owned();
            let sd = self.dep_inverse(jac)? * rhs;
            for i in 0..self.n_dep {
                s[self.dep[i]] = sd[i];
            }
        }
        Some(s)
    }

    /// Newton on the dependent coordinates (input fixed). Once the residual is below the
    /// tolerance one more step is taken: with quadratic convergence it leaves round-off only,
    /// which a residual threshold at round-off level could not detect reliably.
    /// `max_step` limits the update (assembly from a far configuration).
    /// Returns the last residual on failure.
    #[inline]
    fn solve(&self, q: &mut Q, max_iter: usize, max_step: f64) -> Result<Solved, f64> {
        let mut out = Solved {
            frames: EMPTY_FRAMES,
            jac: Jac::zeros(),
            residual_m: 0.0,
            iterations: 0,
        };
        self.solve_into(q, max_iter, max_step, &mut out)?;
        Ok(out)
    }

    /// As [`Self::solve`], written in place.
    #[inline]
    fn solve_into(
        &self,
        q: &mut Q,
        max_iter: usize,
        max_step: f64,
        out: &mut Solved,
    ) -> Result<(), f64> {
        let mut polish = self.n_dep == 0;
        out.iterations = 0;
        loop {
            self.frames_into(q, &mut out.frames);
            let g = self.closure_into(&out.frames, &mut out.jac);
            let residual_m = g.amax();
            out.residual_m = residual_m;
            if !residual_m.is_finite() {
                return Err(residual_m);
            }
            if polish {
                return if residual_m <= self.tol_m {
                    Ok(())
                } else {
                    Err(residual_m)
                };
            }
            if out.iterations as usize >= max_iter {
                return Err(residual_m);
            }
            let Some(inv) = self.dep_inverse(&out.jac) else {
                return Err(residual_m);
            };
            let mut delta = inv * g;
            let big = delta.amax();
            if big > max_step {
                delta *= max_step / big;
            }
            for i in 0..self.n_dep {
                q[self.dep[i]] -= delta[i];
            }
            out.iterations += 1;
            polish = residual_m <= self.tol_m;
        }
    }

    /// Velocities per unit input rate: ω_b and the velocity of each body's point `t_b`.
    #[inline]
    fn velocities(&self, fr: &Frames, qd: &Q) -> Motion {
        let mut m = ZERO_MOTION;
        for k in 0..self.n {
            let b = &self.bodies[k];
            let (wp, vp, tp) = match b.parent {
                GROUND => (0.0, V2::zeros(), V2::zeros()),
                p => (m.w[p], m.v[p], fr.t[p]),
            };
            if b.prismatic {
                m.w[k] = wp;
                m.v[k] = vp + perp(fr.t[k] - tp) * wp + fr.axis[k] * qd[k];
            } else {
                let c = fr.axis[k];
                let vc = vp + perp(c - tp) * wp;
                m.w[k] = wp + b.sign * qd[k];
                m.v[k] = vc + perp(fr.t[k] - c) * m.w[k];
            }
        }
        m
    }

    /// Accelerations (α_b and acceleration of `t_b`) for velocities `vel`, joint velocities
    /// `qd` and joint accelerations `qdd`.
    #[inline]
    fn accelerations(&self, fr: &Frames, vel: &Motion, qd: &Q, qdd: &Q) -> Motion {
        let mut a = ZERO_MOTION;
        for k in 0..self.n {
            let b = &self.bodies[k];
            let (ap, aap, wp, tp) = match b.parent {
                GROUND => (0.0, V2::zeros(), 0.0, V2::zeros()),
                p => (a.w[p], a.v[p], vel.w[p], fr.t[p]),
            };
            if b.prismatic {
                let r = fr.t[k] - tp;
                a.w[k] = ap;
                // Parent point acceleration + Coriolis 2ω×(u q̇) + relative u q̈.
                a.v[k] = aap + perp(r) * ap - r * (wp * wp)
                    + perp(fr.axis[k]) * (2.0 * wp * qd[k])
                    + fr.axis[k] * qdd[k];
            } else {
                let c = fr.axis[k];
                let rc = c - tp;
                let ac = aap + perp(rc) * ap - rc * (wp * wp);
                let w = vel.w[k];
                a.w[k] = ap + b.sign * qdd[k];
                let r = fr.t[k] - c;
                a.v[k] = ac + perp(r) * a.w[k] - r * (w * w);
            }
        }
        a
    }

    /// Acceleration of the current point `x` of `body`.
    #[inline]
    fn point_acc(fr: &Frames, vel: &Motion, acc: &Motion, body: usize, x: V2) -> V2 {
        match body {
            GROUND => V2::zeros(),
            b => {
                let r = x - fr.t[b];
                acc.v[b] + perp(r) * acc.w[b] - r * (vel.w[b] * vel.w[b])
            }
        }
    }

    /// Evaluates positions (Newton), velocity and acceleration ratios and the reduced dynamics
    /// at input position `input` (rad, or m) and rate `input_rate` (rad/s, or m/s).
    /// Allocates nothing; at most [`MAX_NEWTON`] + 1 Newton steps.
    ///
    /// # Errors
    /// [`ModelError::NonFinite`] for a non-finite state, [`ModelError::Unreachable`] outside
    /// the input limits or if Newton fails, [`ModelError::Singular`] if the dependent
    /// Jacobian is singular.
    pub fn evaluate(&self, input: f64, input_rate: f64) -> Result<Evaluation, ModelError> {
        if !(input.is_finite() && input_rate.is_finite()) {
            return Err(ModelError::NonFinite);
        }
        let u = match self.range {
            InputRange::FullTurn => {
                let u = input.rem_euclid(TAU);
                if u >= TAU { 0.0 } else { u }
            }
            InputRange::Limited { lower, upper } => {
                let slack = 1e-12 * (upper - lower);
                if input < lower - slack || input > upper + slack {
                    return Err(ModelError::Unreachable { theta1_rad: input });
                }
                input
            }
        };
        // Newton start: cubic Hermite interpolation of the continuation table.
        let x = ((u - self.table_lo) / self.table_h).clamp(0.0, TABLE_NODES as f64);
        let k = (x.floor() as usize).min(TABLE_NODES - 1);
        let t = x - k as f64;
        let (t2, t3) = (t * t, t * t * t);
        let h00 = 2.0 * t3 - 3.0 * t2 + 1.0;
        let h10 = (t3 - 2.0 * t2 + t) * self.table_h;
        let h01 = -2.0 * t3 + 3.0 * t2;
        let h11 = (t3 - t2) * self.table_h;
        let (q0, q1) = (&self.table_q[k], &self.table_q[k + 1]);
        let (s0, s1) = (&self.table_s[k], &self.table_s[k + 1]);
        let mut q: Q = [0.0; MAX_JOINTS];
        q[self.input] = u;
        for i in 0..self.n_dep {
            q[self.dep[i]] = h00 * q0[i] + h10 * s0[i] + h01 * q1[i] + h11 * s1[i];
        }
        let mut solved = Solved {
            frames: EMPTY_FRAMES,
            jac: Jac::zeros(),
            residual_m: 0.0,
            iterations: 0,
        };
        self.solve_into(&mut q, MAX_NEWTON, f64::INFINITY, &mut solved)
            .map_err(|_| ModelError::Unreachable { theta1_rad: input })?;
        let fr = &solved.frames;

        // Velocities per unit θ̇1 (eq 2.61).
        let singular = ModelError::Singular { theta1_rad: input };
        let mut qd: Q = [0.0; MAX_JOINTS];
        qd[self.input] = 1.0;
        let inv = self.dep_inverse(&solved.jac).ok_or(singular)?;
        if self.n_dep > 0 {
            let rhs = -solved.jac.column(self.input).into_owned();
            let sd = inv * rhs;
            for i in 0..self.n_dep {
                qd[self.dep[i]] = sd[i];
            }
        }
        let vel = self.velocities(fr, &qd);

        // Ṡ θ̇1 per unit θ̇1²: closure-point accelerations with q̈ = 0, then G_d q̈_d = −γ.
        let mut qdd: Q = [0.0; MAX_JOINTS];
        if self.n_dep > 0 {
            let acc0 = self.accelerations(fr, &vel, &qd, &qdd);
            let mut gamma = Dep::zeros();
            for (c, cl) in self.closures[..self.n_loops].iter().enumerate() {
                let x1 = Self::point(fr, cl.body1, cl.p1);
                let x2 = Self::point(fr, cl.body2, cl.p2);
                let d = Self::point_acc(fr, &vel, &acc0, cl.body1, x1)
                    - Self::point_acc(fr, &vel, &acc0, cl.body2, x2);
                gamma[2 * c] = -d.x;
                gamma[2 * c + 1] = -d.y;
            }
            let qdd_d = inv * gamma;
            for i in 0..self.n_dep {
                qdd[self.dep[i]] = qdd_d[i];
            }
        }
        let acc = self.accelerations(fr, &vel, &qd, &qdd);

        // Lagrange–d'Alembert projection (eq 2.62–2.64, corrected): per unit θ̇1.
        let mut mass = 0.0;
        let mut bias = 0.0;
        let mut viscous = 0.0;
        let mut coulomb = 0.0;
        for k in 0..self.n {
            let b = &self.bodies[k];
            let g = Self::point(fr, k, b.com0_m);
            let r = g - fr.t[k];
            let w = vel.w[k];
            let v = vel.v[k] + perp(r) * w;
            let a = acc.v[k] + perp(r) * acc.w[k] - r * (w * w);
            mass += b.mass_kg * v.norm_squared() + b.inertia_kgm2 * w * w;
            bias += b.mass_kg * v.dot(&a) + b.inertia_kgm2 * w * acc.w[k];
            // Joint rotor inertia, damping and friction mapped through the same virtual power:
            // a joint term acting on q̇_j = S_j θ̇1 contributes S_j times itself.
            mass += b.armature * qd[k] * qd[k];
            bias += b.armature * qd[k] * qdd[k];
            viscous += b.damping * qd[k] * qd[k];
            coulomb += b.friction * qd[k].abs();
        }
        let direction = self.coulomb_direction(input_rate);
        let mut positions = q;
        positions[self.input] = input;
        Ok(Evaluation {
            reduced: Reduced {
                mass_kgm2: mass,
                bias_nm: bias * input_rate * input_rate,
                friction_nm: viscous * input_rate + coulomb * direction,
            },
            positions,
            velocity_ratios: qd,
            acceleration_ratios: qdd,
            closure_residual_m: solved.residual_m,
            newton_iterations: solved.iterations,
        })
    }

    /// Absolute angle in the plane (rad, counter-clockwise about the normal from the plane's
    /// first axis, the projection of world x) of the frame of the link carried by joint `i`,
    /// at the state of `ev`: the link angle of the thesis (φ2 = θ1 + θ2, θ3 for the example
    /// files). `None` past the end.
    #[must_use]
    pub fn link_angle_rad(&self, ev: &Evaluation, i: usize) -> Option<f64> {
        if i >= self.n {
            return None;
        }
        let mask = self.bodies[i].ancestors;
        let turned: f64 = (0..self.n)
            .filter(|&j| mask & (1 << j) != 0 && !self.bodies[j].prismatic)
            .map(|j| self.bodies[j].sign * ev.positions[j])
            .sum();
        Some(self.bodies[i].angle0_rad + turned)
    }

    /// Where to draw the mechanism at the state of `ev` (plane coordinates, m): each body from
    /// its joint to the joints it carries and to its loop-closure points, the ground's pivots
    /// joined as the ground link.
    #[must_use]
    pub fn skeleton(&self, ev: &Evaluation) -> Skeleton {
        let fr = self.frames(&ev.positions);
        let pt = |v: V2| [v.x, v.y];
        let mut carried: Vec<Vec<V2>> = vec![Vec::new(); self.n];
        let mut ground: Vec<V2> = Vec::new();
        let mut carry = |body: usize, x: V2, ground: &mut Vec<V2>| match body {
            GROUND => ground.push(x),
            b => carried[b].push(x),
        };
        for (k, b) in self.bodies[..self.n].iter().enumerate() {
            if !b.prismatic {
                carry(b.parent, fr.axis[k], &mut ground);
            }
        }
        for cl in &self.closures[..self.n_loops] {
            carry(cl.body1, Self::point(&fr, cl.body1, cl.p1), &mut ground);
            carry(cl.body2, Self::point(&fr, cl.body2, cl.p2), &mut ground);
        }
        let anchor: Vec<V2> = (0..self.n)
            .map(|k| match (self.bodies[k].prismatic, carried[k].first()) {
                (false, _) => fr.axis[k],
                (true, Some(&x)) => x,
                (true, None) => fr.t[k],
            })
            .collect();
        let mut sk = Skeleton::default();
        for w in ground.windows(2) {
            sk.segments.push([pt(w[0]), pt(w[1])]);
        }
        for k in 0..self.n {
            for &x in &carried[k] {
                if (x - anchor[k]).norm() > 1e-12 {
                    sk.segments.push([pt(anchor[k]), pt(x)]);
                }
            }
            if self.bodies[k].prismatic {
                sk.sliders.push(pt(anchor[k]));
            } else {
                sk.pivots.push(pt(anchor[k]));
            }
        }
        let i = self.input;
        let tip = carried[i].first().copied().unwrap_or(anchor[i]);
        sk.input = [pt(anchor[i]), pt(tip)];
        sk
    }

    /// Movable joints (= moving bodies) in the model.
    #[must_use]
    pub fn joint_count(&self) -> usize {
        self.n
    }

    /// Name of movable joint `i` (model order: parents before children), `None` past the end.
    #[must_use]
    pub fn joint_name(&self, i: usize) -> Option<&str> {
        self.names.get(i).map(String::as_str)
    }

    /// Model index of the movable joint with this name.
    #[must_use]
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// Name of the link (the first of its welded group as found in the file) carried by joint
    /// `i`.
    #[must_use]
    pub fn body_name(&self, i: usize) -> Option<&str> {
        self.body_names.get(i).map(String::as_str)
    }

    /// Model index of the input (actuated) joint.
    #[must_use]
    pub fn input_joint(&self) -> usize {
        self.input
    }

    /// The input's range.
    #[must_use]
    pub fn input_range(&self) -> InputRange {
        self.range
    }

    /// Joint positions of the assembled file configuration (input 0).
    #[must_use]
    pub fn reference_positions(&self) -> [f64; MAX_JOINTS] {
        self.reference
    }

    /// Mass of the rigid body carried by joint `i` (merged subassembly), kg.
    #[must_use]
    pub fn body_mass_kg(&self, i: usize) -> Option<f64> {
        (i < self.n).then(|| self.bodies[i].mass_kg)
    }

    /// Inertia about the plane normal at the centre of mass of body `i`, kg·m².
    #[must_use]
    pub fn body_inertia_kgm2(&self, i: usize) -> Option<f64> {
        (i < self.n).then(|| self.bodies[i].inertia_kgm2)
    }

    /// Unit normal of the plane of motion, world frame.
    #[must_use]
    pub fn plane_normal(&self) -> [f64; 3] {
        self.normal.into()
    }

    /// Smallest |det G_d| / Π‖columns‖ met over the input range at build time: 0 would be a
    /// parallel singularity (for the four-bar, |sin| of the angle between links 2 and 3).
    #[must_use]
    pub fn min_conditioning(&self) -> f64 {
        self.min_conditioning
    }

    /// The model with `d_kgm2` added to the inertia of the body the input joint carries (the
    /// thesis's controller-model error: +0.001 kg·m² on link 1, chapter 5).
    ///
    /// # Errors
    /// `BadValue` if the result would not be positive and finite.
    pub fn with_input_link_inertia_offset(mut self, d_kgm2: f64) -> Result<Self, ErrorKind> {
        let b = &mut self.bodies[self.input];
        let new = b.inertia_kgm2 + d_kgm2;
        if !(new.is_finite() && new > 0.0) {
            return Err(ErrorKind::BadValue {
                attribute: "link inertia offset",
                value: d_kgm2.to_string(),
                expected: "an offset leaving the inertia positive",
            });
        }
        b.inertia_kgm2 = new;
        Ok(self)
    }

    /// The model with extra terms on the input joint, link side: viscous friction
    /// (N·m·s/rad), Coulomb friction (N·m) and reflected rotor inertia (kg·m²; a motor-side
    /// inertia J_r enters as J_r·ratio²). The plant effects of a simulation configuration
    /// (`simulation.plant`) map onto these.
    ///
    /// # Errors
    /// `BadValue` if a term is negative or not finite.
    pub fn with_input_joint_terms(
        mut self,
        viscous_nms_per_rad: f64,
        coulomb_nm: f64,
        rotor_inertia_link_kgm2: f64,
    ) -> Result<Self, ErrorKind> {
        for (attribute, v) in [
            ("viscous_nms_per_rad", viscous_nms_per_rad),
            ("coulomb_nm", coulomb_nm),
            ("rotor_inertia_link_kgm2", rotor_inertia_link_kgm2),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ErrorKind::BadValue {
                    attribute,
                    value: v.to_string(),
                    expected: "a non-negative number",
                });
            }
        }
        let b = &mut self.bodies[self.input];
        b.damping += viscous_nms_per_rad;
        b.friction += coulomb_nm;
        b.armature += rotor_inertia_link_kgm2;
        Ok(self)
    }

    /// Smooths the Coulomb friction of the joints (URDF `<dynamics friction>`, MJCF
    /// `frictionloss`) to `f·tanh(θ̇1 / speed)`; 0 (the default) keeps the sign law. As
    /// `RobotParams::coulomb_smoothing_rad_s` of the hand model.
    ///
    /// # Errors
    /// `BadValue` if `speed_rad_s` is negative or not finite; the model is unchanged.
    pub fn set_coulomb_smoothing_rad_s(&mut self, speed_rad_s: f64) -> Result<(), ErrorKind> {
        if !(speed_rad_s.is_finite() && speed_rad_s >= 0.0) {
            return Err(ErrorKind::BadValue {
                attribute: "coulomb_smoothing_rad_s",
                value: speed_rad_s.to_string(),
                expected: "a non-negative number",
            });
        }
        self.coulomb_smoothing_rad_s = speed_rad_s;
        Ok(())
    }

    /// Replaces the transmission ratio (motor turns per input turn).
    ///
    /// # Errors
    /// `BadValue` if the ratio is not positive and finite; the model is unchanged.
    pub fn set_transmission_ratio(&mut self, ratio: f64) -> Result<(), ErrorKind> {
        if !(ratio.is_finite() && ratio > 0.0) {
            return Err(ErrorKind::BadValue {
                attribute: "transmission_ratio",
                value: ratio.to_string(),
                expected: "a positive number",
            });
        }
        self.ratio = ratio;
        Ok(())
    }
}

/// Standard parameters per body of [`PlanarModel::regressor`]: mass, first moment (x, y, in
/// the world frame at the reference configuration), inertia about the image of the world
/// origin (I_com + m·|c|²), and the joint's armature (link side), viscous and Coulomb friction.
pub const BODY_STANDARD_PARAMETERS: usize = 7;

/// Names of the [`BODY_STANDARD_PARAMETERS`], in order.
pub const BODY_STANDARD_NAMES: [&str; BODY_STANDARD_PARAMETERS] =
    ["m", "mcx", "mcy", "Io", "armature", "damping", "friction"];

impl PlanarModel {
    /// The standard parameters, [`BODY_STANDARD_PARAMETERS`] per body in joint order, in
    /// which [`PlanarModel::regressor`] is linear.
    #[must_use]
    pub fn standard_parameters(&self) -> Vec<f64> {
        let mut p = Vec::with_capacity(self.n * BODY_STANDARD_PARAMETERS);
        for b in &self.bodies[..self.n] {
            let c = b.com0_m;
            p.extend_from_slice(&[
                b.mass_kg,
                b.mass_kg * c.x,
                b.mass_kg * c.y,
                b.inertia_kgm2 + b.mass_kg * c.norm_squared(),
                b.armature,
                b.damping,
                b.friction,
            ]);
        }
        p
    }

    /// The regressor row at (θ1, θ̇1, θ̈1): `row · standard_parameters()` is
    /// [`Model::inverse_dynamics`]. Column j is the inverse dynamics of this mechanism with
    /// the unit parameter vector e_j (every other body massless and frictionless), from the
    /// kinematics of [`PlanarModel::evaluate`]: each body's kinetic energy is linear in its
    /// (m, m·c, I_o) and each joint term in its coefficient.
    ///
    /// # Errors
    /// As [`PlanarModel::evaluate`]; [`ModelError::NonFinite`] for a non-finite acceleration.
    pub fn regressor(
        &self,
        input: f64,
        input_rate: f64,
        input_acc: f64,
    ) -> Result<Vec<f64>, ModelError> {
        if !input_acc.is_finite() {
            return Err(ModelError::NonFinite);
        }
        let ev = self.evaluate(input, input_rate)?;
        let (qd, qdd) = (&ev.velocity_ratios, &ev.acceleration_ratios);
        let fr = self.frames(&ev.positions);
        let vel = self.velocities(&fr, qd);
        let acc = self.accelerations(&fr, &vel, qd, qdd);
        let (a1, v1_sq) = (input_acc, input_rate * input_rate);
        let direction = self.coulomb_direction(input_rate);
        let mut row = Vec::with_capacity(self.n * BODY_STANDARD_PARAMETERS);
        for k in 0..self.n {
            let (w, alpha) = (vel.w[k], acc.w[k]);
            let (vt, at) = (vel.v[k], acc.v[k]);
            // Mass and bias coefficients (per θ̇1², per θ̇1²) of a unit first moment along the
            // body's image u of a reference axis: r = R·c enters v = v_t + perp(r)·w and
            // a = a_t + perp(r)·α − r·w².
            let moment = |u: V2| {
                let pu = perp(u);
                (
                    2.0 * w * vt.dot(&pu),
                    alpha * vt.dot(&pu) - w * w * vt.dot(&u) + w * at.dot(&pu),
                )
            };
            let (c, s) = (fr.cos[k], fr.sin[k]);
            let (mx_mass, mx_bias) = moment(V2::new(c, s));
            let (my_mass, my_bias) = moment(V2::new(-s, c));
            row.extend_from_slice(&[
                vt.norm_squared() * a1 + vt.dot(&at) * v1_sq,
                mx_mass * a1 + mx_bias * v1_sq,
                my_mass * a1 + my_bias * v1_sq,
                w * w * a1 + w * alpha * v1_sq,
                qd[k] * qd[k] * a1 + qd[k] * qdd[k] * v1_sq,
                qd[k] * qd[k] * input_rate,
                qd[k].abs() * direction,
            ]);
        }
        Ok(row)
    }
}

impl Model for PlanarModel {
    #[inline]
    fn reduced(&self, theta1_rad: f64, theta1d_rad_s: f64) -> Result<Reduced, ModelError> {
        Ok(self.evaluate(theta1_rad, theta1d_rad_s)?.reduced)
    }

    #[inline]
    fn transmission_ratio(&self) -> f64 {
        self.ratio
    }
}
