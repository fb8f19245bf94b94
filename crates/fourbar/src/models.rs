//! The model every command runs on: the hand-derived four-bar of the `robot` section (thesis
//! chapter 2), or the planar model imported from `model.file` / `--model FILE` (chapter 3), so
//! that an imported model drives the controller and the simulated plant as in thesis 6.2.1.
//!
//! [`AnyModel`] is one type for both, so the controller, the plant, the runner and the
//! real-time loop are monomorphised once; its [`Model`] implementation is a `match` (static
//! dispatch, no indirection in the 1-kHz loop).
//!
//! ```
//! use fourbar::config::Config;
//! use fourbar::models::{AnyModel, plant_and_controller};
//!
//! let mut cfg = Config::default();
//! cfg.model.file = Some(concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples/fourbar.urdf").into());
//! let (plant, ctrl) = plant_and_controller(&cfg).unwrap();
//! assert!(matches!(plant, AnyModel::Planar(_)));
//! assert!(matches!(ctrl.inner, AnyModel::Planar(_)));
//! ```

use std::path::{Path, PathBuf};

use fourbar_core::{FourBarModel, Model, ModelError, Reduced};
use prototype::PlanarModel;

use crate::config::Config;
use crate::controller::ScaledModel;
use crate::error::Error;

/// The hand-derived four-bar or an imported planar mechanism.
#[derive(Clone, Debug)]
// The planar model is held inline on purpose: no pointer to chase in the control step, and
// there are only ever two or three of these per process.
#[allow(clippy::large_enum_variant)]
pub enum AnyModel {
    /// The hand-derived model of the `robot` section (chapter 2).
    FourBar(FourBarModel),
    /// A model imported from a URDF or MJCF file (chapter 3).
    Planar(PlanarModel),
}

impl Model for AnyModel {
    #[inline]
    fn reduced(&self, theta1_rad: f64, theta1d_rad_s: f64) -> Result<Reduced, ModelError> {
        match self {
            Self::FourBar(m) => m.reduced(theta1_rad, theta1d_rad_s),
            Self::Planar(m) => m.reduced(theta1_rad, theta1d_rad_s),
        }
    }

    #[inline]
    fn transmission_ratio(&self) -> f64 {
        match self {
            Self::FourBar(m) => m.transmission_ratio(),
            Self::Planar(m) => m.transmission_ratio(),
        }
    }

    #[inline]
    fn step_rk4(
        &self,
        theta1_rad: f64,
        theta1d_rad_s: f64,
        tau: f64,
        h_s: f64,
    ) -> Result<[f64; 2], ModelError> {
        match self {
            Self::FourBar(m) => m.step_rk4(theta1_rad, theta1d_rad_s, tau, h_s),
            Self::Planar(m) => m.step_rk4(theta1_rad, theta1d_rad_s, tau, h_s),
        }
    }
}

/// The mechanism file a command uses: `--model FILE` if given, else the configuration's
/// `model.file`.
#[must_use]
pub fn model_path<'a>(cfg: &'a Config, flag: Option<&'a Path>) -> Option<&'a Path> {
    flag.or(cfg.model.file.as_deref())
}

/// Sets `cfg.model.file` from a command's `--model FILE` (kept as given: relative to the
/// working directory), so the runner, the logs and the real-time loop all see it.
pub fn apply_flag(cfg: &mut Config, flag: Option<&Path>) {
    if let Some(p) = flag {
        cfg.model.file = Some(PathBuf::from(p));
    }
}

/// Imports `model.file`, if the configuration names one.
///
/// # Errors
/// [`Error::Model`] (exit code 2) with `file:line:column: element: reason` when the file
/// cannot be read or is refused.
pub fn load_model_file(cfg: &Config) -> Result<Option<PlanarModel>, Error> {
    cfg.model
        .file
        .as_deref()
        .map(|p| prototype::load(p).map_err(Error::Model))
        .transpose()
}

/// The imported plant: the file's model plus the `robot` section's drive terms and the
/// `simulation.plant` effects on the input joint (as `runner::plant_params` adds them to the
/// hand model).
fn planar_plant(cfg: &Config, mut m: PlanarModel) -> Result<PlanarModel, Error> {
    let (r, e) = (&cfg.robot, &cfg.simulation.plant);
    let ratio = m.transmission_ratio();
    // A motor-side rotor inertia J_r is seen at the link as J_r·N² (N motor turns per turn).
    let rotor_link = (r.rotor_inertia_kgm2 + e.rotor_inertia_kgm2) * ratio * ratio;
    m = m
        .with_input_joint_terms(
            r.viscous_nms_per_rad + e.viscous_nms_per_rad,
            r.coulomb_nm + e.coulomb_nm,
            rotor_link,
        )
        .map_err(|k| Error::field("simulation.plant", k))?;
    // Same rule as the hand plant: the robot's smoothing, else the plant effects'.
    let smoothing = if r.coulomb_smoothing_rad_s == 0.0 {
        e.coulomb_smoothing_rad_s
    } else {
        r.coulomb_smoothing_rad_s
    };
    m.set_coulomb_smoothing_rad_s(smoothing)
        .map_err(|k| Error::field("simulation.plant.coulomb_smoothing_rad_s", k))?;
    Ok(m)
}

/// The file's model with the `robot` section's drive terms on the input joint: viscous and
/// Coulomb friction, the rotor inertia reflected through the transmission, the Coulomb
/// smoothing.
fn with_robot_drive_terms(cfg: &Config, m: PlanarModel) -> Result<PlanarModel, Error> {
    let r = &cfg.robot;
    let ratio = m.transmission_ratio();
    let mut m = m
        .with_input_joint_terms(
            r.viscous_nms_per_rad,
            r.coulomb_nm,
            r.rotor_inertia_kgm2 * ratio * ratio,
        )
        .map_err(|k| Error::field("robot", k))?;
    m.set_coulomb_smoothing_rad_s(r.coulomb_smoothing_rad_s)
        .map_err(|k| Error::field("robot.coulomb_smoothing_rad_s", k))?;
    Ok(m)
}

/// The imported controller model: the file's model with the `robot` section's drive terms,
/// the configured inertia offset on the input link (thesis 5.1.2: +0.001 kg·m² on link 1)
/// and the inertia scale.
fn planar_controller(cfg: &Config, m: PlanarModel) -> Result<ScaledModel<AnyModel>, Error> {
    let me = &cfg.controller.model_error;
    let m = with_robot_drive_terms(cfg, m)?
        .with_input_link_inertia_offset(me.link1_inertia_offset_kgm2)
        .map_err(|k| Error::field("controller.model_error.link1_inertia_offset_kgm2", k))?;
    Ok(ScaledModel {
        inner: AnyModel::Planar(m),
        inertia_scale: me.inertia_scale,
    })
}

/// The nominal model of the configuration, without plant effects or model error (what
/// `fourbar inverse-dynamics` evaluates): `FourBarModel::new(robot)`, or the imported model
/// with the `robot` section's drive terms.
///
/// # Errors
/// As [`load_model_file`]; [`Error::Config`] for an invalid `robot` section.
pub fn nominal_model(cfg: &Config) -> Result<AnyModel, Error> {
    let r = &cfg.robot;
    match load_model_file(cfg)? {
        Some(m) => Ok(AnyModel::Planar(with_robot_drive_terms(cfg, m)?)),
        None => FourBarModel::new(*r)
            .map(AnyModel::FourBar)
            .map_err(|e| Error::field("robot", e)),
    }
}

/// The simulated plant's model: the imported model of `model.file` with the plant effects, or
/// [`crate::runner::plant_model`].
///
/// # Errors
/// As [`load_model_file`]; [`Error::Config`] for plant effects the model refuses.
pub fn plant_model(cfg: &Config) -> Result<AnyModel, Error> {
    match load_model_file(cfg)? {
        Some(m) => Ok(AnyModel::Planar(planar_plant(cfg, m)?)),
        None => Ok(AnyModel::FourBar(crate::runner::plant_model(cfg)?)),
    }
}

/// The controller's model: the imported model of `model.file` with the configured model
/// error, or [`crate::runner::controller_model`].
///
/// # Errors
/// As [`load_model_file`]; [`Error::Config`] for a model error the model refuses.
pub fn controller_model(cfg: &Config) -> Result<ScaledModel<AnyModel>, Error> {
    match load_model_file(cfg)? {
        Some(m) => planar_controller(cfg, m),
        None => hand_controller(cfg),
    }
}

/// [`crate::runner::controller_model`] as a [`ScaledModel`] of [`AnyModel`].
fn hand_controller(cfg: &Config) -> Result<ScaledModel<AnyModel>, Error> {
    let c = crate::runner::controller_model(cfg)?;
    Ok(ScaledModel {
        inner: AnyModel::FourBar(c.inner),
        inertia_scale: c.inertia_scale,
    })
}

/// Both models, reading the mechanism file once.
///
/// # Errors
/// As [`plant_model`] and [`controller_model`].
pub fn plant_and_controller(cfg: &Config) -> Result<(AnyModel, ScaledModel<AnyModel>), Error> {
    match load_model_file(cfg)? {
        Some(m) => Ok((
            AnyModel::Planar(planar_plant(cfg, m.clone())?),
            planar_controller(cfg, m)?,
        )),
        None => Ok((
            AnyModel::FourBar(crate::runner::plant_model(cfg)?),
            hand_controller(cfg)?,
        )),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    fn with_file(name: &str) -> Config {
        let mut cfg = Config::default();
        cfg.model.file = Some(
            PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("../../examples")
                .join(name),
        );
        cfg
    }

    /// Plant effects and the controller's model error land on the imported model as on the
    /// hand model: compare the reduced dynamics of both at a few states.
    #[test]
    fn effects_and_model_error_match_the_hand_model() {
        let mut cfg = with_file("fourbar.urdf");
        cfg.simulation.plant.viscous_nms_per_rad = 0.003;
        cfg.simulation.plant.coulomb_nm = 0.01;
        cfg.simulation.plant.rotor_inertia_kgm2 = 2e-6;
        cfg.controller.model_error.inertia_scale = 1.3;
        let (p, c) = plant_and_controller(&cfg).unwrap();
        let hand_p = crate::runner::plant_model(&cfg).unwrap();
        let hand_c = crate::runner::controller_model(&cfg).unwrap();
        for (th, w) in [(0.1, 2.0), (1.4, -3.0), (2.9, 0.5)] {
            let (a, b) = (p.reduced(th, w).unwrap(), hand_p.reduced(th, w).unwrap());
            assert!(
                (a.mass_kgm2 - b.mass_kgm2).abs() <= 1e-12 * b.mass_kgm2,
                "{a:?} {b:?}"
            );
            assert!((a.bias_nm - b.bias_nm).abs() <= 1e-12, "{a:?} {b:?}");
            assert!(
                (a.friction_nm - b.friction_nm).abs() <= 1e-12,
                "{a:?} {b:?}"
            );
            let (a, b) = (c.reduced(th, w).unwrap(), hand_c.reduced(th, w).unwrap());
            assert!(
                (a.mass_kgm2 - b.mass_kgm2).abs() <= 1e-12 * b.mass_kgm2,
                "{a:?} {b:?}"
            );
            assert!((a.bias_nm - b.bias_nm).abs() <= 1e-12, "{a:?} {b:?}");
        }
        // The offset changed the controller's inertia: 1.3 × (M̄ + 0.001 at θ1's link).
        let plain = prototype::load(cfg.model.file.as_ref().unwrap()).unwrap();
        let m0 = plain.reduced(0.5, 0.0).unwrap().mass_kgm2;
        let mc = c.reduced(0.5, 0.0).unwrap().mass_kgm2;
        assert!((mc - 1.3 * (m0 + 0.001)).abs() < 1e-12, "{mc} vs {m0}");
    }

    #[test]
    fn flag_overrides_the_configuration() {
        let mut cfg = with_file("fourbar.urdf");
        assert_eq!(model_path(&cfg, None), cfg.model.file.as_deref());
        let flag = Path::new("other.xml");
        assert_eq!(model_path(&cfg, Some(flag)), Some(flag));
        apply_flag(&mut cfg, Some(flag));
        assert_eq!(cfg.model.file.as_deref(), Some(flag));
    }

    #[test]
    fn a_missing_file_is_a_model_error_with_exit_code_2() {
        let cfg = with_file("no-such-file.urdf");
        let e = plant_model(&cfg).unwrap_err();
        assert!(matches!(e, Error::Model(_)), "{e:?}");
        assert_eq!(e.exit_code(), 2);
        assert!(
            e.to_string()
                .contains("no-such-file.urdf: cannot read the file"),
            "{e}"
        );
    }
}
