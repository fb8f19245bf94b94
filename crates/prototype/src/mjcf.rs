//! MJCF (MuJoCo XML) reader for the subset that describes a planar closed chain:
//!
//! - `<compiler angle="degree|radian" eulerseq="xyz">` (MuJoCo's defaults: degrees, `xyz`);
//! - nested `<body name pos quat|euler|axisangle>` in `<worldbody>`; a body without a joint is
//!   welded to its parent (merged into one rigid body, as a fixed joint in URDF);
//! - `<inertial pos quat mass diaginertia|fullinertia>` (inertia from geoms is not computed:
//!   moving bodies need an explicit `<inertial>`);
//! - at most one `<joint type="hinge|slide" pos axis range limited damping frictionloss
//!   armature>` per body;
//! - `<equality><connect body1 body2 anchor/>` (anchor in body1's frame; body2's point is where
//!   the anchor lies in the file's configuration, as MuJoCo defines it) or `<connect site1
//!   site2/>`;
//! - `<actuator><motor joint gear/>`: the actuated joint and the transmission ratio (`gear`:
//!   joint torque per actuator torque, i.e. motor turns per joint turn).
//!
//! Anything else that would change the dynamics (joint defaults, welds, other equality kinds,
//! other actuators, includes) is refused with a message rather than ignored.

use std::collections::HashMap;

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use roxmltree::Node;

use crate::description::xml::{Ctx, children, first_child, location};
use crate::description::{
    ClosureDesc, Description, Inertial, JointDesc, JointKind, LinkDesc, check_inertial,
};
use crate::error::{ErrorKind, ImportError};

struct Settings {
    /// Multiplier from the file's angle unit to radians.
    angle: f64,
    eulerseq: [u8; 3],
}

struct Reader<'f> {
    ctx: Ctx<'f>,
    settings: Settings,
    links: Vec<LinkDesc>,
    world: Vec<Isometry3<f64>>,
    joints: Vec<JointDesc>,
    link_index: HashMap<String, usize>,
    joint_index: HashMap<String, usize>,
    sites: HashMap<String, (usize, Vector3<f64>)>,
}

/// Deepest nesting of `<body>` elements read (a planar one-DOF mechanism needs a handful).
pub const MAX_BODY_DEPTH: usize = 200;

fn unsupported(ctx: Ctx<'_>, node: Node<'_, '_>, what: &str) -> ImportError {
    ctx.err(
        node,
        ErrorKind::Unsupported {
            what: what.to_owned(),
        },
    )
}

impl Reader<'_> {
    /// Orientation of a body or inertial frame: quat (w x y z), euler, or axisangle.
    fn orientation(&self, node: Node<'_, '_>) -> Result<UnitQuaternion<f64>, ImportError> {
        let ctx = self.ctx;
        let given = ["quat", "euler", "axisangle", "xyaxes", "zaxis"]
            .iter()
            .filter(|a| node.attribute(**a).is_some())
            .count();
        if given > 1 {
            return Err(unsupported(
                ctx,
                node,
                "more than one orientation attribute on one element",
            ));
        }
        if let Some([w, x, y, z]) = ctx.opt_numbers::<4>(node, "quat")? {
            let q = nalgebra::Quaternion::new(w, x, y, z);
            if q.norm() <= 1e-12 {
                return Err(ctx.err(
                    node,
                    ErrorKind::BadValue {
                        attribute: "quat",
                        value: node.attribute("quat").unwrap_or_default().to_owned(),
                        expected: "a non-zero quaternion w x y z",
                    },
                ));
            }
            return Ok(UnitQuaternion::from_quaternion(q));
        }
        if let Some(e) = ctx.opt_numbers::<3>(node, "euler")? {
            // MuJoCo: lowercase axes rotate with the frame (post-multiply), uppercase stay
            // fixed (pre-multiply).
            let mut q = UnitQuaternion::identity();
            for (i, &c) in self.settings.eulerseq.iter().enumerate() {
                let axis = match c.to_ascii_lowercase() {
                    b'x' => Vector3::x_axis(),
                    b'y' => Vector3::y_axis(),
                    _ => Vector3::z_axis(),
                };
                let r = UnitQuaternion::from_axis_angle(&axis, e[i] * self.settings.angle);
                q = if c.is_ascii_lowercase() { q * r } else { r * q };
            }
            return Ok(q);
        }
        if let Some([x, y, z, a]) = ctx.opt_numbers::<4>(node, "axisangle")? {
            let axis = Vector3::new(x, y, z);
            if axis.norm() <= 1e-12 {
                return Err(ctx.err(
                    node,
                    ErrorKind::BadValue {
                        attribute: "axisangle",
                        value: node.attribute("axisangle").unwrap_or_default().to_owned(),
                        expected: "a non-zero axis and an angle",
                    },
                ));
            }
            return Ok(UnitQuaternion::from_axis_angle(
                &Unit::new_normalize(axis),
                a * self.settings.angle,
            ));
        }
        if given == 1 {
            return Err(unsupported(
                ctx,
                node,
                "xyaxes/zaxis orientations (use quat, euler or axisangle)",
            ));
        }
        Ok(UnitQuaternion::identity())
    }

    fn inertial(
        &self,
        body: Node<'_, '_>,
        world: &Isometry3<f64>,
    ) -> Result<Option<Inertial>, ImportError> {
        let ctx = self.ctx;
        let Some(node) = first_child(body, "inertial") else {
            return Ok(None);
        };
        let pos = ctx.vec3_or(node, "pos", [0.0; 3])?;
        let [mass] = ctx.numbers::<1>(node, "mass", ctx.req(node, "mass")?)?;
        let tensor = match (
            ctx.opt_numbers::<3>(node, "diaginertia")?,
            ctx.opt_numbers::<6>(node, "fullinertia")?,
        ) {
            (Some(d), None) => Matrix3::from_diagonal(&Vector3::from(d)),
            // MuJoCo order: I11 I22 I33 I12 I13 I23.
            (None, Some([a, b, c, ab, ac, bc])) => Matrix3::new(a, ab, ac, ab, b, bc, ac, bc, c),
            (None, None) => {
                return Err(ctx.err(
                    node,
                    ErrorKind::MissingAttribute {
                        name: "diaginertia",
                    },
                ));
            }
            (Some(_), Some(_)) => {
                return Err(unsupported(
                    ctx,
                    node,
                    "both diaginertia and fullinertia on one <inertial>",
                ));
            }
        };
        check_inertial(mass, &tensor).map_err(|k| ctx.err(node, k))?;
        let frame = world * Isometry3::from_parts(Translation3::from(pos), self.orientation(node)?);
        let r = frame.rotation.to_rotation_matrix();
        Ok(Some(Inertial {
            mass_kg: mass,
            com_m: frame.translation.vector,
            inertia_kgm2: r.matrix() * tensor * r.matrix().transpose(),
        }))
    }

    fn body(
        &mut self,
        node: Node<'_, '_>,
        parent: usize,
        parent_world: Isometry3<f64>,
        depth: usize,
    ) -> Result<(), ImportError> {
        let ctx = self.ctx;
        // Bodies are read recursively: a bound on the nesting keeps the stack bounded.
        if depth > MAX_BODY_DEPTH {
            return Err(unsupported(
                ctx,
                node,
                &format!("<body> nested more than {MAX_BODY_DEPTH} levels deep"),
            ));
        }
        for tag in ["frame", "include", "composite", "flexcomp", "replicate"] {
            if let Some(n) = first_child(node, tag) {
                return Err(unsupported(ctx, n, &format!("<{tag}> inside a body")));
            }
        }
        if let Some(f) = first_child(node, "freejoint") {
            return Err(ctx.err(
                f,
                ErrorKind::UnsupportedJointType {
                    found: "free".to_owned(),
                },
            ));
        }
        let name = ctx.req(node, "name")?.to_owned();
        let pos = ctx.vec3_or(node, "pos", [0.0; 3])?;
        let world =
            parent_world * Isometry3::from_parts(Translation3::from(pos), self.orientation(node)?);
        let index = self.links.len();
        if self.link_index.insert(name.clone(), index).is_some() {
            return Err(ctx.err(node, ErrorKind::DuplicateName { name }));
        }
        let inertial = self.inertial(node, &world)?;
        self.links.push(LinkDesc {
            name: name.clone(),
            location: location(node),
            inertial,
            frame_x: world.rotation * Vector3::x(),
        });
        self.world.push(world);
        for s in children(node, "site") {
            if let Some(sname) = s.attribute("name") {
                let p = ctx.vec3_or(s, "pos", [0.0; 3])?;
                let w = (world * Point3::from(p)).coords;
                if self.sites.insert(sname.to_owned(), (index, w)).is_some() {
                    return Err(ctx.err(
                        s,
                        ErrorKind::DuplicateName {
                            name: sname.to_owned(),
                        },
                    ));
                }
            }
        }
        let joint_nodes: Vec<Node<'_, '_>> = children(node, "joint").collect();
        let joint = match joint_nodes.as_slice() {
            [] => JointDesc {
                name: format!("{name} (welded)"),
                location: location(node),
                kind: JointKind::Fixed,
                parent,
                child: index,
                origin_m: world.translation.vector,
                axis: Vector3::z(),
                limits: None,
                damping: 0.0,
                friction: 0.0,
                armature: 0.0,
            },
            [j] => self.joint(*j, parent, index, &world)?,
            [_, second, ..] => {
                return Err(unsupported(
                    ctx,
                    *second,
                    "more than one joint in one body (split the body, one joint each)",
                ));
            }
        };
        if joint.kind != JointKind::Fixed
            && self
                .joint_index
                .insert(joint.name.clone(), self.joints.len())
                .is_some()
        {
            return Err(ctx.err(
                joint_nodes[0],
                ErrorKind::DuplicateName { name: joint.name },
            ));
        }
        self.joints.push(joint);
        for child in children(node, "body") {
            self.body(child, index, world, depth + 1)?;
        }
        Ok(())
    }

    fn joint(
        &self,
        j: Node<'_, '_>,
        parent: usize,
        child: usize,
        world: &Isometry3<f64>,
    ) -> Result<JointDesc, ImportError> {
        let ctx = self.ctx;
        if j.attribute("class").is_some() {
            return Err(unsupported(
                ctx,
                j,
                "joint classes (write the attributes on the joint)",
            ));
        }
        let ty = j.attribute("type").unwrap_or("hinge");
        let kind = match ty {
            "hinge" => JointKind::Revolute,
            "slide" => JointKind::Prismatic,
            "ball" | "free" => {
                return Err(ctx.err(
                    j,
                    ErrorKind::UnsupportedJointType {
                        found: ty.to_owned(),
                    },
                ));
            }
            other => {
                return Err(ctx.err(
                    j,
                    ErrorKind::UnknownJointType {
                        found: other.to_owned(),
                    },
                ));
            }
        };
        let name = ctx.req(j, "name")?.to_owned();
        let pos = ctx.vec3_or(j, "pos", [0.0; 3])?;
        let axis = ctx.axis(j, "axis", [0.0, 0.0, 1.0])?;
        let range = ctx.opt_numbers::<2>(j, "range")?;
        let limited = match j.attribute("limited").unwrap_or("auto") {
            "true" => true,
            "false" => false,
            "auto" => range.is_some(),
            other => {
                return Err(ctx.err(
                    j,
                    ErrorKind::BadValue {
                        attribute: "limited",
                        value: other.to_owned(),
                        expected: "true, false or auto",
                    },
                ));
            }
        };
        let limits = match (limited, range) {
            (false, _) => None,
            (true, None) => {
                return Err(ctx.err(j, ErrorKind::MissingAttribute { name: "range" }));
            }
            (true, Some([lo, hi])) => {
                if lo >= hi {
                    return Err(ctx.err(
                        j,
                        ErrorKind::BadValue {
                            attribute: "range",
                            value: format!("{lo} {hi}"),
                            expected: "lower < upper",
                        },
                    ));
                }
                let unit = if kind == JointKind::Revolute {
                    self.settings.angle
                } else {
                    1.0
                };
                Some((lo * unit, hi * unit))
            }
        };
        Ok(JointDesc {
            name,
            location: location(j),
            kind,
            parent,
            child,
            origin_m: (world * Point3::from(pos)).coords,
            axis: world.rotation * axis,
            limits,
            damping: ctx.non_negative_or(j, "damping", 0.0)?,
            friction: ctx.non_negative_or(j, "frictionloss", 0.0)?,
            armature: ctx.non_negative_or(j, "armature", 0.0)?,
        })
    }

    fn body_ref(&self, node: Node<'_, '_>, attribute: &'static str) -> Result<usize, ImportError> {
        let name = self.ctx.req(node, attribute)?;
        if name == "world" {
            return Ok(0);
        }
        self.link_index.get(name).copied().ok_or_else(|| {
            self.ctx.err(
                node,
                ErrorKind::UnknownName {
                    name: name.to_owned(),
                },
            )
        })
    }

    fn connect(&self, c: Node<'_, '_>, n: usize) -> Result<ClosureDesc, ImportError> {
        let ctx = self.ctx;
        let name = c
            .attribute("name")
            .map_or_else(|| format!("connect{n}"), str::to_owned);
        let site = |attribute: &'static str| {
            let s = ctx.req(c, attribute)?;
            self.sites
                .get(s)
                .copied()
                .ok_or_else(|| ctx.err(c, ErrorKind::UnknownName { name: s.to_owned() }))
        };
        let (link1, point1_m, link2, point2_m) = if c.attribute("site1").is_some() {
            let (l1, p1) = site("site1")?;
            let (l2, p2) = site("site2")?;
            (l1, p1, l2, p2)
        } else {
            let l1 = self.body_ref(c, "body1")?;
            let l2 = if c.attribute("body2").is_some() {
                self.body_ref(c, "body2")?
            } else {
                0
            };
            let [x, y, z] = ctx.numbers::<3>(c, "anchor", ctx.req(c, "anchor")?)?;
            let p = (self.world[l1] * Point3::new(x, y, z)).coords;
            (l1, p, l2, p)
        };
        Ok(ClosureDesc {
            name,
            location: location(c),
            link1,
            point1_m,
            link2,
            point2_m,
        })
    }
}

/// Reads a parsed MJCF document into a [`Description`].
///
/// # Errors
/// Malformed or unsupported elements, non-physical inertia, unknown bodies, sites or joints.
pub fn parse(doc: &roxmltree::Document<'_>, file: &str) -> Result<Description, ImportError> {
    crate::description::xml::forget_positions();
    let ctx = Ctx { file };
    let root = doc.root_element();
    if root.tag_name().name() != "mujoco" {
        return Err(ctx.err(
            root,
            ErrorKind::UnknownFormat {
                root: root.tag_name().name().to_owned(),
            },
        ));
    }
    if let Some(i) = first_child(root, "include") {
        return Err(unsupported(ctx, i, "<include> (merge the files into one)"));
    }
    for d in root
        .descendants()
        .filter(|d| d.tag_name().name() == "default")
    {
        if let Some(j) = first_child(d, "joint") {
            return Err(unsupported(
                ctx,
                j,
                "joint defaults (write damping and the like on each joint)",
            ));
        }
    }
    let mut settings = Settings {
        angle: std::f64::consts::PI / 180.0,
        eulerseq: *b"xyz",
    };
    if let Some(c) = first_child(root, "compiler") {
        match c.attribute("angle") {
            None | Some("degree") => {}
            Some("radian") => settings.angle = 1.0,
            Some(other) => {
                return Err(ctx.err(
                    c,
                    ErrorKind::BadValue {
                        attribute: "angle",
                        value: other.to_owned(),
                        expected: "degree or radian",
                    },
                ));
            }
        }
        if let Some(seq) = c.attribute("eulerseq") {
            let b = seq.as_bytes();
            if b.len() != 3 || !b.iter().all(|c| b"xyzXYZ".contains(c)) {
                return Err(ctx.err(
                    c,
                    ErrorKind::BadValue {
                        attribute: "eulerseq",
                        value: seq.to_owned(),
                        expected: "three of x, y, z (lowercase intrinsic, uppercase extrinsic)",
                    },
                ));
            }
            settings.eulerseq = [b[0], b[1], b[2]];
        }
    }
    let gravity_m_s2 = match first_child(root, "option") {
        Some(o) => ctx.vec3_or(o, "gravity", [0.0, 0.0, -9.81])?,
        None => Vector3::new(0.0, 0.0, -9.81),
    };
    let worldbody = ctx.child(root, "worldbody")?;
    let mut reader = Reader {
        ctx,
        settings,
        links: vec![LinkDesc {
            name: "world".to_owned(),
            location: location(worldbody),
            inertial: None,
            frame_x: Vector3::x(),
        }],
        world: vec![Isometry3::identity()],
        joints: Vec::new(),
        link_index: HashMap::new(),
        joint_index: HashMap::new(),
        sites: HashMap::new(),
    };
    for s in children(worldbody, "site") {
        if let Some(name) = s.attribute("name") {
            let p = ctx.vec3_or(s, "pos", [0.0; 3])?;
            reader.sites.insert(name.to_owned(), (0, p));
        }
    }
    for b in children(worldbody, "body") {
        reader.body(b, 0, Isometry3::identity(), 1)?;
    }
    let mut closures = Vec::new();
    if let Some(eq) = first_child(root, "equality") {
        for (n, c) in eq.children().filter(|c| c.is_element()).enumerate() {
            match c.tag_name().name() {
                "connect" => closures.push(reader.connect(c, n)?),
                other => {
                    return Err(unsupported(
                        ctx,
                        c,
                        &format!("equality <{other}> (only <connect> closes a planar loop)"),
                    ));
                }
            }
        }
    }
    let mut input_joint = None;
    let mut transmission_ratio = 1.0;
    if let Some(act) = first_child(root, "actuator") {
        for (n, a) in act.children().filter(|c| c.is_element()).enumerate() {
            if a.tag_name().name() != "motor" || n > 0 {
                return Err(unsupported(
                    ctx,
                    a,
                    "actuators other than one <motor> on the input joint",
                ));
            }
            let jname = ctx.req(a, "joint")?;
            let k = *reader.joint_index.get(jname).ok_or_else(|| {
                ctx.err(
                    a,
                    ErrorKind::UnknownName {
                        name: jname.to_owned(),
                    },
                )
            })?;
            if let Some(g) = a.attribute("gear") {
                let first = g.split_whitespace().next().unwrap_or_default();
                let [ratio] = ctx.numbers::<1>(a, "gear", first)?;
                if ratio <= 0.0 {
                    return Err(ctx.err(
                        a,
                        ErrorKind::BadValue {
                            attribute: "gear",
                            value: g.to_owned(),
                            expected: "a positive gear ratio",
                        },
                    ));
                }
                transmission_ratio = ratio;
            }
            input_joint = Some(k);
        }
    }
    Ok(Description {
        file: file.to_owned(),
        links: reader.links,
        joints: reader.joints,
        closures,
        input_joint,
        transmission_ratio,
        gravity_m_s2,
    })
}
