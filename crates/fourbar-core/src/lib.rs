//! fourbar-core: the model of the thesis's one-degree-of-freedom four-bar parallel robot,
//! `#![no_std]` and without `alloc`, so the same code runs in the offline simulation, in the
//! real-time loop and on a microcontroller.
//!
//! - [`params`]: [`RobotParams`] (thesis Table 2.1 in SI), validation, Grashof class.
//! - [`kinematics`]: closed-form position of both assembly branches, velocity and acceleration
//!   ratios, singularity margins.
//! - [`dynamics`]: [`FourBarModel`], the reduced dynamics M̄(θ1) θ̈1 + F̄(θ1, θ̇1) = τ by the
//!   Lagrange–d'Alembert projection (thesis eq 2.42–2.64, corrected), implementing [`Model`].
//! - [`trajectory`]: the seventh-degree rest-to-rest move ([`Poly7`]) and the ILC cycle
//!   ([`IlcCycle`]).
//! - [`control`]: the PD/PID computed-torque law ([`ComputedTorque`]) returning every term.
//! - [`controller`]: the controller that runs ([`Controller`]): reference table, learned
//!   correction (the `ilc` crate), computed torque, saturation with anti-windup, the
//!   between-cycle update — in fixed storage, constructible in place.
//! - [`integrate`]: fixed-step RK4 and eighth-order Runge–Kutta ([`Integrator`]).
//! - [`plant`]: the simulated robot ([`Plant`]).
//!
//! Conventions (see the workspace's MODEL.md): SI units; O = (0, 0) is link 1's pivot and
//! P = (−l, 0) link 3's; θ1 and θ3 absolute, θ2 relative to link 1; torques link-side unless
//! named `motor`.
//!
//! ```
//! use fourbar_core::{
//!     ComputedTorque, FourBarModel, Integrator, Model, PidGains, Plant, Poly7, RobotParams,
//!     Trajectory,
//! };
//!
//! // Thesis 5.1.2: Tr = 0.25 s gives λ = 25.08, Kp = 3λ², Ki = λ³, Kd = 3λ.
//! let gains = PidGains::pid_from_response_time(0.25);
//! assert!((gains.kp - 1887.0192).abs() < 1e-9);
//! assert!((gains.ki - 15775.480512).abs() < 1e-8);
//! assert!((gains.kd - 75.24).abs() < 1e-12);
//!
//! // The 0 → π move in 0.5 s is half-way, at peak speed 35π/8 rad/s, at its midpoint.
//! let mv = Poly7::new(0.0, core::f64::consts::PI, 0.5);
//! let mid = mv.sample(0.25);
//! assert!((mid.pos_rad - core::f64::consts::FRAC_PI_2).abs() < 1e-15);
//! assert!((mid.vel_rad_s - 35.0 * core::f64::consts::PI / 8.0).abs() < 1e-13);
//!
//! // The chain closes to round-off; at θ1 = 0 links 1, P and B are collinear and the
//! // rocker angle follows from the law of cosines on the triangle (d2, d3, l + d1).
//! let model = FourBarModel::new(RobotParams::default())?;
//! let pos = model.kinematics(0.0)?;
//! assert!(pos.closure_residual_m < 1e-16);
//! let p = model.params();
//! let rho = p.l_m + p.d1_m;
//! let cos_theta3 = (p.d3_m * p.d3_m + rho * rho - p.d2_m * p.d2_m) / (2.0 * p.d3_m * rho);
//! assert!((pos.theta3_rad - libm::acos(cos_theta3)).abs() < 1e-14);
//!
//! // Computed torque with the exact model holds the plant on the reference.
//! let ct = ComputedTorque::new(model, gains);
//! let mut plant = Plant::new(model, 0.0, Integrator::Rk8);
//! let dt = 1e-3;
//! for k in 0..500 {
//!     let r = mv.sample(k as f64 * dt);
//!     let terms = ct.evaluate(&r, plant.theta1_rad, plant.theta1d_rad_s, 0.0)?;
//!     plant.step(terms.tau_link_unsat_nm, dt)?;
//! }
//! assert!((plant.theta1_rad - core::f64::consts::PI).abs() < 1e-3);
//! assert_eq!(model.motor_torque_nm(0.04), 0.01); // 1:4 pulley
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![no_std]
#![warn(missing_docs)]

#[cfg(feature = "alloc")]
extern crate alloc;

pub mod control;
pub mod controller;
pub mod dynamics;
pub mod error;
pub mod integrate;
pub mod kinematics;
pub mod model;
pub mod params;
pub mod plant;
pub mod trajectory;

pub use control::{ComputedTorque, CtTerms, PidGains};
pub use controller::{
    AntiWindup, Command, ControlError, Controller, ControllerSettings, CycleSummary, Saturation,
    StepOutput,
};
pub use dynamics::FourBarModel;
pub use error::ModelError;
pub use integrate::Integrator;
pub use kinematics::{Position, Ratios};
pub use model::{Model, Reduced};
pub use params::{Branch, Grashof, ParamError, RobotParams};
pub use plant::Plant;
pub use trajectory::{CycleShape, IlcCycle, Poly7, Setpoint, Trajectory};
