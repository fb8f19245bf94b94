//! The 3D scene of a run log: the linkage at its measured and its desired pose, and the motor
//! torque, as `foxglove.SceneUpdate` messages (Foxglove's published protobuf schema) on
//! [`TOPIC_SCENE`].
//!
//! The writer thread builds one scene from every [`SceneSource::every_samples`]-th logged
//! sample: the mechanism's joint positions come from its kinematics at the measured and at the
//! desired crank angle ([`Kinematics`]), so the control loop sends nothing extra. Coordinates
//! are the mechanism's plane (x, y; z = 0), metres, in frame [`SCENE_FRAME`].

use std::fmt;
use std::sync::Arc;

use fourbar_core::FourBarModel;
use foxglove::schemas::{
    ArrowPrimitive, Color, CubePrimitive, FrameTransform, FrameTransforms, LinePrimitive, Point3,
    Pose, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, Timestamp, Vector3,
    line_primitive,
};
use prototype::PlanarModel;

/// Topic of the scene (`foxglove.SceneUpdate`, protobuf).
pub const TOPIC_SCENE: &str = "/fourbar/scene";
/// Frame of every scene entity.
pub const SCENE_FRAME: &str = "fourbar";
/// Entity ids: the measured linkage, the desired ("ghost") linkage, the torque arrow.
pub const ENTITY_MEASURED: &str = "measured";
/// See [`ENTITY_MEASURED`].
pub const ENTITY_DESIRED: &str = "desired";
/// See [`ENTITY_MEASURED`].
pub const ENTITY_TORQUE: &str = "torque";

/// The mechanism's pose at one input angle, in its plane (m).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Linkage {
    /// Link segments (from, to): for the four-bar ground O–P, crank O–B, coupler B–C, rocker
    /// P–C, in this order.
    pub links: Vec<[[f64; 2]; 2]>,
    /// Revolute joints.
    pub joints: Vec<[f64; 2]>,
    /// Sliders (prismatic joints), drawn as blocks.
    pub sliders: Vec<[f64; 2]>,
    /// The driven link's pivot and tip: the torque arrow sits at the tip, across the link.
    pub crank: [[f64; 2]; 2],
}

/// The kinematics that places the linkage at a crank angle (rad); `None` where the mechanism
/// does not assemble.
pub type Kinematics = Arc<dyn Fn(f64) -> Option<Linkage> + Send + Sync>;

/// What the logger needs to draw the scene.
#[derive(Clone)]
pub struct SceneSource {
    /// The mechanism's kinematics.
    pub kinematics: Kinematics,
    /// One scene every this many samples (20 at 1 kHz: 50 Hz of robot time).
    pub every_samples: u32,
    /// The link-side torque limit, N·m: the arrow is [`ARROW_AT_LIMIT_M`] long there.
    pub torque_limit_nm: f64,
}

impl fmt::Debug for SceneSource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("SceneSource")
            .field("every_samples", &self.every_samples)
            .field("torque_limit_nm", &self.torque_limit_nm)
            .finish_non_exhaustive()
    }
}

/// Length of the torque arrow at the torque limit, m.
pub const ARROW_AT_LIMIT_M: f64 = 0.1;

/// The four-bar of thesis chapter 2: O = (0, 0), B = d1 e(θ1), C from the closed form, P = (−l, 0).
#[must_use]
pub fn four_bar(model: FourBarModel) -> Kinematics {
    Arc::new(move |theta1: f64| {
        let pos = model.kinematics(theta1).ok()?;
        let p = [-model.params().l_m, 0.0];
        let o = [0.0, 0.0];
        Some(Linkage {
            links: vec![[o, p], [o, pos.b_m], [pos.b_m, pos.c_m], [p, pos.c_m]],
            joints: vec![o, p, pos.b_m, pos.c_m],
            sliders: Vec::new(),
            crank: [o, pos.b_m],
        })
    })
}

/// An imported planar mechanism: each body drawn from its joint to the joints it carries and
/// to its loop-closure points.
#[must_use]
pub fn planar(model: PlanarModel) -> Kinematics {
    Arc::new(move |theta1: f64| {
        let ev = model.evaluate(theta1, 0.0).ok()?;
        let s = model.skeleton(&ev);
        Some(Linkage {
            links: s.segments,
            joints: s.pivots,
            sliders: s.sliders,
            crank: s.input,
        })
    })
}

fn p3(p: [f64; 2]) -> Point3 {
    Point3 {
        x: p[0],
        y: p[1],
        z: 0.0,
    }
}

fn pose_at(p: [f64; 2], yaw: f64) -> Pose {
    let (s, c) = (0.5 * yaw).sin_cos();
    Pose {
        position: Some(Vector3 {
            x: p[0],
            y: p[1],
            z: 0.0,
        }),
        orientation: Some(Quaternion {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }),
    }
}

fn entity(id: &str, ts: Timestamp, l: &Linkage, color: Color, thickness: f64) -> SceneEntity {
    let mut points = Vec::with_capacity(2 * l.links.len());
    for [a, b] in &l.links {
        points.push(p3(*a));
        points.push(p3(*b));
    }
    let d = 2.5 * thickness;
    SceneEntity {
        timestamp: Some(ts),
        frame_id: SCENE_FRAME.into(),
        id: id.into(),
        lines: vec![LinePrimitive {
            r#type: line_primitive::Type::LineList as i32,
            pose: Some(pose_at([0.0, 0.0], 0.0)),
            thickness,
            scale_invariant: false,
            points,
            color: Some(color),
            ..LinePrimitive::default()
        }],
        spheres: l
            .joints
            .iter()
            .map(|&j| SpherePrimitive {
                pose: Some(pose_at(j, 0.0)),
                size: Some(Vector3 { x: d, y: d, z: d }),
                color: Some(color),
            })
            .collect(),
        cubes: l
            .sliders
            .iter()
            .map(|&j| CubePrimitive {
                pose: Some(pose_at(j, 0.0)),
                size: Some(Vector3 {
                    x: 4.0 * d,
                    y: 2.0 * d,
                    z: 2.0 * d,
                }),
                color: Some(color),
            })
            .collect(),
        ..SceneEntity::default()
    }
}

/// The scene at one sample: measured linkage (solid), desired linkage (ghost), torque arrow
/// across the crank at its tip (counter-clockwise positive, length ∝ torque / limit).
#[must_use]
pub fn scene_update(
    log_time_ns: u64,
    measured: &Linkage,
    desired: Option<&Linkage>,
    tau_link_nm: f64,
    torque_limit_nm: f64,
) -> SceneUpdate {
    let ts = timestamp(log_time_ns);
    let scale = l_scale(measured);
    let mut entities = vec![entity(
        ENTITY_MEASURED,
        ts,
        measured,
        Color {
            r: 0.15,
            g: 0.45,
            b: 0.85,
            a: 1.0,
        },
        0.02 * scale,
    )];
    if let Some(d) = desired {
        entities.push(entity(
            ENTITY_DESIRED,
            ts,
            d,
            Color {
                r: 0.6,
                g: 0.6,
                b: 0.6,
                a: 0.35,
            },
            0.014 * scale,
        ));
    }
    let [pivot, tip] = measured.crank;
    let along = (tip[1] - pivot[1]).atan2(tip[0] - pivot[0]);
    let ratio = if torque_limit_nm > 0.0 && tau_link_nm.is_finite() {
        (tau_link_nm / torque_limit_nm).clamp(-1.0, 1.0)
    } else {
        0.0
    };
    let yaw = along + std::f64::consts::FRAC_PI_2 * ratio.signum();
    let length = ARROW_AT_LIMIT_M * scale * ratio.abs();
    let head = (0.3 * length).min(0.03 * scale);
    entities.push(SceneEntity {
        timestamp: Some(ts),
        frame_id: SCENE_FRAME.into(),
        id: ENTITY_TORQUE.into(),
        arrows: vec![ArrowPrimitive {
            pose: Some(pose_at(tip, yaw)),
            shaft_length: (length - head).max(0.0),
            shaft_diameter: 0.012 * scale,
            head_length: head,
            head_diameter: 0.03 * scale,
            color: Some(Color {
                r: 0.9,
                g: 0.3,
                b: 0.1,
                a: 1.0,
            }),
        }],
        ..SceneEntity::default()
    });
    SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
}

/// A size for the drawing relative to the mechanism: its longest link over 0.3 m (the
/// thesis four-bar's scale), so small and large mechanisms look alike.
fn l_scale(l: &Linkage) -> f64 {
    let longest = l
        .links
        .iter()
        .map(|[a, b]| (b[0] - a[0]).hypot(b[1] - a[1]))
        .fold(0.0, f64::max);
    if longest > 0.0 { longest / 0.3 } else { 1.0 }
}

/// The scene of a run of `model` configured by `cfg`: about 50 frames per second of robot time,
/// the arrow scaled to the controller's torque limit (else the motor's, else the thesis motor's
/// nominal 0.128 N·m, motor side).
#[must_use]
pub fn source_for(model: &crate::models::AnyModel, cfg: &crate::config::Config) -> SceneSource {
    use fourbar_core::Model;
    let ratio = model.transmission_ratio();
    let torque_limit_nm = cfg.torque_limit_link_nm(ratio).abs();
    let period = cfg.simulation.period_s;
    let every = if period > 0.0 {
        (0.02 / period).round().max(1.0) as u32
    } else {
        1
    };
    SceneSource {
        kinematics: match model {
            crate::models::AnyModel::FourBar(m) => four_bar(*m),
            crate::models::AnyModel::Planar(m) => planar(m.clone()),
        },
        every_samples: every,
        torque_limit_nm,
    }
}

/// Topic of the frame tree (`foxglove.FrameTransforms`, protobuf): [`WORLD_FRAME`] →
/// [`SCENE_FRAME`], identity, with every scene (a 3D panel needs a known frame to draw in, and
/// one sent with each scene is found after any seek).
pub const TOPIC_TF: &str = "/fourbar/tf";
/// Root frame of the tree.
pub const WORLD_FRAME: &str = "world";

/// The frame tree at `log_time_ns`.
#[must_use]
pub fn frame_transforms(log_time_ns: u64) -> FrameTransforms {
    FrameTransforms {
        transforms: vec![FrameTransform {
            timestamp: Some(timestamp(log_time_ns)),
            parent_frame_id: WORLD_FRAME.into(),
            child_frame_id: SCENE_FRAME.into(),
            translation: Some(Vector3 {
                x: 0.0,
                y: 0.0,
                z: 0.0,
            }),
            rotation: Some(Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            }),
        }],
    }
}

fn timestamp(log_time_ns: u64) -> Timestamp {
    Timestamp::new(
        u32::try_from(log_time_ns / 1_000_000_000).unwrap_or(u32::MAX),
        (log_time_ns % 1_000_000_000) as u32,
    )
}

/// Topic of the torque limits (JSON, [`TorqueLimits`]), written with every scene so that a
/// plot of `/fourbar/sample.tau_link_nm` can draw the limit as two lines across the same time.
pub const TOPIC_LIMITS: &str = "/fourbar/limits";

/// The link-side torque limit the controller saturates at, as two series (one message of the
/// limits topic).
#[derive(
    Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
pub struct TorqueLimits {
    /// Time since the start of the run, s.
    pub t_s: f64,
    /// Upper link-side torque limit, N·m.
    pub tau_link_max_nm: f64,
    /// Lower link-side torque limit, N·m.
    pub tau_link_min_nm: f64,
}
