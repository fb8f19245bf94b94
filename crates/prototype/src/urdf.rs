//! URDF reader: `<link>` with `<inertial>`, `<joint>` of type revolute, continuous, prismatic
//! or fixed, the standard `<transmission>` for the actuated joint and its reduction, and one
//! extension, `<loop_closure>`, because URDF can only describe trees.
//!
//! ```xml
//! <loop_closure name="pin_c" type="revolute">
//!   <parent link="link2"/>               <!-- the two links the pin joins -->
//!   <child link="link3"/>
//!   <parent_origin xyz="0.149225 0 0"/>  <!-- pin centre in link2's frame, m -->
//!   <child_origin xyz="0.1143 0 0"/>     <!-- pin centre in link3's frame, m -->
//! </loop_closure>
//! ```
//!
//! Other URDF tools ignore the unknown element, so the file still loads (as the open tree) in
//! them. Frames follow the URDF specification: joint origin `xyz` + `rpy` (fixed-axis roll,
//! pitch, yaw: R = Rz(yaw)·Ry(pitch)·Rx(roll)) places the joint frame, which is the child link's
//! frame at zero joint position; the axis is in the joint frame (default x); `<inertial>` origin
//! places the centre of mass and the axes of `<inertia>` in the link frame.

use std::collections::HashMap;

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use roxmltree::Node;

use crate::description::xml::{Ctx, children, first_child};
use crate::description::{
    ClosureDesc, Description, Inertial, JointDesc, JointKind, LinkDesc, check_inertial,
};
use crate::error::{ErrorKind, ImportError};

/// `<origin xyz rpy>` as an isometry (identity when the element is absent).
fn origin(ctx: Ctx<'_>, parent: Node<'_, '_>, tag: &str) -> Result<Isometry3<f64>, ImportError> {
    let Some(o) = first_child(parent, tag) else {
        return Ok(Isometry3::identity());
    };
    let xyz = ctx.vec3_or(o, "xyz", [0.0; 3])?;
    let rpy = ctx.vec3_or(o, "rpy", [0.0; 3])?;
    let rot = Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]);
    Ok(Isometry3::from_parts(
        Translation3::from(xyz),
        UnitQuaternion::from_rotation_matrix(&rot),
    ))
}

struct RawLink {
    name: String,
    node_index: usize,
    /// Centre of mass frame in the link frame, mass, inertia in that frame.
    inertial: Option<LocalInertial>,
}

struct RawJoint {
    name: String,
    kind: JointKind,
    parent: usize,
    child: usize,
    origin: Isometry3<f64>,
    axis: Vector3<f64>,
    limits: Option<(f64, f64)>,
    damping: f64,
    friction: f64,
}

/// Centre-of-mass frame in the link frame, mass, inertia in that frame.
type LocalInertial = (Isometry3<f64>, f64, Matrix3<f64>);

fn read_inertial(ctx: Ctx<'_>, link: Node<'_, '_>) -> Result<Option<LocalInertial>, ImportError> {
    let Some(inertial) = first_child(link, "inertial") else {
        return Ok(None);
    };
    let frame = origin(ctx, inertial, "origin")?;
    let mass_node = ctx.child(inertial, "mass")?;
    let [mass] = ctx.numbers::<1>(mass_node, "value", ctx.req(mass_node, "value")?)?;
    let inertia = ctx.child(inertial, "inertia")?;
    let mut c = [0.0; 6];
    for (slot, name) in c.iter_mut().zip(["ixx", "ixy", "ixz", "iyy", "iyz", "izz"]) {
        let [v] = ctx.numbers::<1>(inertia, name, ctx.req(inertia, name)?)?;
        *slot = v;
    }
    let [ixx, ixy, ixz, iyy, iyz, izz] = c;
    let tensor = Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
    check_inertial(mass, &tensor).map_err(|kind| {
        let node = if matches!(kind, ErrorKind::NonPositiveMass { .. }) {
            mass_node
        } else {
            inertia
        };
        ctx.err(node, kind)
    })?;
    Ok(Some((frame, mass, tensor)))
}

fn read_joint(
    ctx: Ctx<'_>,
    j: Node<'_, '_>,
    link_index: &HashMap<String, usize>,
) -> Result<RawJoint, ImportError> {
    let name = ctx.req(j, "name")?.to_owned();
    let ty = ctx.req(j, "type")?;
    let kind = match ty {
        "revolute" | "continuous" => JointKind::Revolute,
        "prismatic" => JointKind::Prismatic,
        "fixed" => JointKind::Fixed,
        "floating" | "planar" => {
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
    if let Some(m) = first_child(j, "mimic") {
        return Err(ctx.err(
            m,
            ErrorKind::Unsupported {
                what: "<mimic> joints (couple joints with a <loop_closure> instead)".to_owned(),
            },
        ));
    }
    let link_of = |tag: &'static str| -> Result<usize, ImportError> {
        let node = ctx.child(j, tag)?;
        let link = ctx.req(node, "link")?;
        link_index.get(link).copied().ok_or_else(|| {
            ctx.err(
                node,
                ErrorKind::UnknownName {
                    name: link.to_owned(),
                },
            )
        })
    };
    let parent = link_of("parent")?;
    let child = link_of("child")?;
    let origin = origin(ctx, j, "origin")?;
    let axis = match first_child(j, "axis") {
        Some(a) => ctx.axis(a, "xyz", [1.0, 0.0, 0.0])?,
        None => Vector3::x(),
    };
    let limits = match (ty, first_child(j, "limit")) {
        ("revolute" | "prismatic", Some(l)) => {
            let lower = ctx.number_or(l, "lower", 0.0)?;
            let upper = ctx.number_or(l, "upper", 0.0)?;
            if lower >= upper {
                return Err(ctx.err(
                    l,
                    ErrorKind::BadValue {
                        attribute: "upper",
                        value: format!("{upper} (lower = {lower})"),
                        expected: "upper > lower",
                    },
                ));
            }
            Some((lower, upper))
        }
        _ => None,
    };
    let (damping, friction) = match first_child(j, "dynamics") {
        Some(d) => (
            ctx.non_negative_or(d, "damping", 0.0)?,
            ctx.non_negative_or(d, "friction", 0.0)?,
        ),
        None => (0.0, 0.0),
    };
    Ok(RawJoint {
        name,
        kind,
        parent,
        child,
        origin,
        axis,
        limits,
        damping,
        friction,
    })
}

/// Reads the `<transmission>`: the actuated joint's name and the reduction.
fn read_transmission<'a, 'i>(
    ctx: Ctx<'_>,
    robot: Node<'a, 'i>,
) -> Result<Option<(Node<'a, 'i>, String, f64)>, ImportError> {
    let mut found = None;
    for t in children(robot, "transmission") {
        if found.is_some() {
            return Err(ctx.err(
                t,
                ErrorKind::Unsupported {
                    what: "more than one <transmission> (one actuated joint only)".to_owned(),
                },
            ));
        }
        let joint = ctx.child(t, "joint")?;
        let name = ctx.req(joint, "name")?.to_owned();
        // ROS 1 style puts <mechanicalReduction> in <actuator>; the old style directly in
        // <transmission>.
        let reduction = first_child(t, "actuator")
            .and_then(|a| first_child(a, "mechanicalReduction"))
            .or_else(|| first_child(t, "mechanicalReduction"));
        let ratio = match reduction {
            Some(r) => {
                let text = r.text().unwrap_or_default().trim();
                match text.parse::<f64>() {
                    Ok(v) if v.is_finite() && v > 0.0 => v,
                    _ => {
                        return Err(ctx.err(
                            r,
                            ErrorKind::BadValue {
                                attribute: "mechanicalReduction",
                                value: text.to_owned(),
                                expected: "a positive number (motor turns per joint turn)",
                            },
                        ));
                    }
                }
            }
            None => 1.0,
        };
        found = Some((t, name, ratio));
    }
    Ok(found)
}

/// Most `<link>` (and most `<joint>`) elements read: a planar one-DOF mechanism has a few
/// movable joints; welded parts of a CAD export add some, not thousands.
pub const MAX_ELEMENTS: usize = 10_000;

/// Reads a parsed URDF document into a [`Description`].
///
/// # Errors
/// Malformed XML, missing or invalid elements, non-physical inertia, links and joints that do
/// not form one tree, unknown links in closures or transmissions.
pub fn parse(doc: &roxmltree::Document<'_>, file: &str) -> Result<Description, ImportError> {
    crate::description::xml::forget_positions();
    let ctx = Ctx { file };
    let robot = doc.root_element();
    if robot.tag_name().name() != "robot" {
        return Err(ctx.err(
            robot,
            ErrorKind::UnknownFormat {
                root: robot.tag_name().name().to_owned(),
            },
        ));
    }
    let link_nodes: Vec<Node<'_, '_>> = children(robot, "link").collect();
    let joint_nodes: Vec<Node<'_, '_>> = children(robot, "joint").collect();
    for (what, found) in [("links", link_nodes.len()), ("joints", joint_nodes.len())] {
        if found > MAX_ELEMENTS {
            return Err(ctx.err(
                robot,
                ErrorKind::TooLarge {
                    what,
                    found,
                    max: MAX_ELEMENTS,
                },
            ));
        }
    }
    let mut raw_links = Vec::with_capacity(link_nodes.len());
    let mut link_index = HashMap::new();
    for (i, l) in link_nodes.iter().enumerate() {
        let name = ctx.req(*l, "name")?.to_owned();
        if link_index.insert(name.clone(), i).is_some() {
            return Err(ctx.err(*l, ErrorKind::DuplicateName { name }));
        }
        raw_links.push(RawLink {
            name,
            node_index: i,
            inertial: read_inertial(ctx, *l)?,
        });
    }
    if raw_links.is_empty() {
        return Err(ctx.err(robot, ErrorKind::MissingElement { name: "link" }));
    }
    let mut raw_joints = Vec::with_capacity(joint_nodes.len());
    let mut joint_names = HashMap::new();
    let mut parent_joint: Vec<Option<usize>> = vec![None; raw_links.len()];
    for (k, j) in joint_nodes.iter().enumerate() {
        let rj = read_joint(ctx, *j, &link_index)?;
        if joint_names.insert(rj.name.clone(), k).is_some() {
            return Err(ctx.err(*j, ErrorKind::DuplicateName { name: rj.name }));
        }
        if parent_joint[rj.child].is_some() {
            return Err(ctx.err(
                *j,
                ErrorKind::BadTree {
                    reason: format!(
                        "link \"{}\" is the child of two joints (close loops with \
                         <loop_closure>)",
                        raw_links[rj.child].name
                    ),
                },
            ));
        }
        parent_joint[rj.child] = Some(k);
        raw_joints.push(rj);
    }
    let roots: Vec<usize> = (0..raw_links.len())
        .filter(|&i| parent_joint[i].is_none())
        .collect();
    let root = match roots.as_slice() {
        [r] => *r,
        [] => {
            return Err(ctx.err(
                robot,
                ErrorKind::BadTree {
                    reason: "every link has a parent joint: the joints form a cycle".to_owned(),
                },
            ));
        }
        _ => {
            let names: Vec<&str> = roots.iter().map(|&r| raw_links[r].name.as_str()).collect();
            return Err(ctx.err(
                robot,
                ErrorKind::BadTree {
                    reason: format!(
                        "{} links have no parent joint ({}); exactly one (the ground) may",
                        names.len(),
                        names.join(", ")
                    ),
                },
            ));
        }
    };

    // World poses at zero joint positions, root first (breadth first keeps parents first).
    let mut world: Vec<Option<Isometry3<f64>>> = vec![None; raw_links.len()];
    world[root] = Some(Isometry3::identity());
    // Each link's child joints, listed once: the walk is then linear in the links and joints.
    let mut child_joints: Vec<Vec<usize>> = vec![Vec::new(); raw_links.len()];
    for (k, rj) in raw_joints.iter().enumerate() {
        child_joints[rj.parent].push(k);
    }
    let mut order = vec![root];
    let mut head = 0;
    while head < order.len() {
        let p = order[head];
        head += 1;
        for rj in child_joints[p].iter().map(|&k| &raw_joints[k]) {
            if world[rj.child].is_none() {
                world[rj.child] = world[p].map(|w| w * rj.origin);
                order.push(rj.child);
            }
        }
    }
    if order.len() != raw_links.len() {
        let lost: Vec<&str> = (0..raw_links.len())
            .filter(|&i| world[i].is_none())
            .map(|i| raw_links[i].name.as_str())
            .collect();
        return Err(ctx.err(
            robot,
            ErrorKind::BadTree {
                reason: format!(
                    "links {} are not connected to the root \"{}\" (the joints among them form a \
                     cycle)",
                    lost.join(", "),
                    raw_links[root].name
                ),
            },
        ));
    }
    // Description order: ground first, then breadth-first.
    let mut new_index = vec![0usize; raw_links.len()];
    for (n, &old) in order.iter().enumerate() {
        new_index[old] = n;
    }
    let mut links = Vec::with_capacity(raw_links.len());
    for &old in &order {
        let rl = &raw_links[old];
        let w = world[old].unwrap_or_else(Isometry3::identity);
        let inertial = rl.inertial.map(|(frame, mass_kg, tensor)| {
            let com = w * frame;
            let r = com.rotation.to_rotation_matrix();
            Inertial {
                mass_kg,
                com_m: com.translation.vector,
                inertia_kgm2: r.matrix() * tensor * r.matrix().transpose(),
            }
        });
        links.push(LinkDesc {
            name: rl.name.clone(),
            location: crate::description::xml::location(link_nodes[rl.node_index]),
            inertial,
            frame_x: w.rotation * Vector3::x(),
        });
    }
    let mut joints = Vec::with_capacity(raw_joints.len());
    for (k, rj) in raw_joints.iter().enumerate() {
        let frame = world[rj.parent].unwrap_or_else(Isometry3::identity) * rj.origin;
        joints.push(JointDesc {
            name: rj.name.clone(),
            location: crate::description::xml::location(joint_nodes[k]),
            kind: rj.kind,
            parent: new_index[rj.parent],
            child: new_index[rj.child],
            origin_m: frame.translation.vector,
            axis: frame.rotation * rj.axis,
            limits: rj.limits,
            damping: rj.damping,
            friction: rj.friction,
            armature: 0.0,
        });
    }

    let mut closures = Vec::new();
    for c in children(robot, "loop_closure") {
        let name = ctx.req(c, "name")?.to_owned();
        if let Some(ty) = c.attribute("type") {
            if ty != "revolute" {
                return Err(ctx.err(
                    c,
                    ErrorKind::Unsupported {
                        what: format!(
                            "loop closure type \"{ty}\" (only \"revolute\": a pin joining two \
                             points)"
                        ),
                    },
                ));
            }
        }
        let side = |tag: &'static str, origin_tag: &'static str| {
            let node = ctx.child(c, tag)?;
            let link = ctx.req(node, "link")?;
            let old = *link_index.get(link).ok_or_else(|| {
                ctx.err(
                    node,
                    ErrorKind::UnknownName {
                        name: link.to_owned(),
                    },
                )
            })?;
            let local = match first_child(c, origin_tag) {
                Some(o) => ctx.vec3_or(o, "xyz", [0.0; 3])?,
                None => Vector3::zeros(),
            };
            let w = world[old].unwrap_or_else(Isometry3::identity);
            Ok::<_, ImportError>((new_index[old], (w * nalgebra::Point3::from(local)).coords))
        };
        let (link1, point1_m) = side("parent", "parent_origin")?;
        let (link2, point2_m) = side("child", "child_origin")?;
        closures.push(ClosureDesc {
            name,
            location: crate::description::xml::location(c),
            link1,
            point1_m,
            link2,
            point2_m,
        });
    }

    let (input_joint, transmission_ratio) = match read_transmission(ctx, robot)? {
        Some((t, name, ratio)) => {
            let k = *joint_names
                .get(&name)
                .ok_or_else(|| ctx.err(t, ErrorKind::UnknownName { name: name.clone() }))?;
            if raw_joints[k].kind == JointKind::Fixed {
                return Err(ctx.err(
                    t,
                    ErrorKind::BadValue {
                        attribute: "joint",
                        value: name,
                        expected: "a movable joint to actuate",
                    },
                ));
            }
            (Some(k), ratio)
        }
        None => (None, 1.0),
    };

    Ok(Description {
        file: file.to_owned(),
        links,
        joints,
        closures,
        input_joint,
        transmission_ratio,
        gravity_m_s2: Vector3::new(0.0, 0.0, -9.81),
    })
}
