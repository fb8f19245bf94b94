//! The format-independent mechanism description both importers produce: links with their
//! inertial properties and joints with their axes, all in the world frame at the file's own
//! configuration (every joint coordinate zero), plus the loop closures and the actuated joint.
//!
//! Working in the world frame at the reference configuration lets the planar model use the
//! product-of-exponentials form (each joint a rotation about a fixed world point or a
//! translation along a fixed world direction, composed root to leaf), which is the same for URDF
//! (joint frame = child link frame) and MJCF (joint placed inside the child body).

use nalgebra::{Matrix3, Vector3};

use crate::error::{ErrorKind, ImportError, Location};

/// Mass properties of one link, world frame at the reference configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inertial {
    /// Mass, kg (> 0).
    pub mass_kg: f64,
    /// Centre of mass, world frame, m.
    pub com_m: Vector3<f64>,
    /// Inertia tensor about the centre of mass, world axes, kg·m².
    pub inertia_kgm2: Matrix3<f64>,
}

/// One link (URDF `<link>`, MJCF `<body>`).
#[derive(Clone, Debug, PartialEq)]
pub struct LinkDesc {
    /// Its name.
    pub name: String,
    /// Where it is defined.
    pub location: Location,
    /// Mass properties; `None` for a massless link (allowed only on the ground).
    pub inertial: Option<Inertial>,
    /// The x axis of the link's own frame, world frame at the reference configuration (gives
    /// the absolute link angle in the plane).
    pub frame_x: Vector3<f64>,
}

/// The kinds of joint between links.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis (URDF revolute/continuous, MJCF hinge).
    Revolute,
    /// Translation along the axis (URDF prismatic, MJCF slide).
    Prismatic,
    /// Welded: the two links form one rigid body (URDF fixed, MJCF body without joint).
    Fixed,
}

/// One joint of the tree.
#[derive(Clone, Debug, PartialEq)]
pub struct JointDesc {
    /// Its name.
    pub name: String,
    /// Where it is defined.
    pub location: Location,
    /// Kind.
    pub kind: JointKind,
    /// Index of the parent link in [`Description::links`].
    pub parent: usize,
    /// Index of the child link.
    pub child: usize,
    /// A point on the axis (revolute), world frame at the reference configuration, m.
    pub origin_m: Vector3<f64>,
    /// Unit axis, world frame at the reference configuration. Positive joint motion is a
    /// right-handed rotation about it, or a translation along it.
    pub axis: Vector3<f64>,
    /// Position limits (rad or m); `None` for a continuous joint.
    pub limits: Option<(f64, f64)>,
    /// Viscous damping, N·m·s/rad (or N·s/m).
    pub damping: f64,
    /// Coulomb friction, N·m (or N).
    pub friction: f64,
    /// Rotor/armature inertia reflected to this joint, kg·m² (or kg).
    pub armature: f64,
}

/// A loop closure: two points, one on each link, that must coincide (a revolute pin in the
/// plane).
#[derive(Clone, Debug, PartialEq)]
pub struct ClosureDesc {
    /// Its name.
    pub name: String,
    /// Where it is defined.
    pub location: Location,
    /// First link.
    pub link1: usize,
    /// The point on the first link, world frame at the reference configuration, m.
    pub point1_m: Vector3<f64>,
    /// Second link.
    pub link2: usize,
    /// The point on the second link, world frame at the reference configuration, m.
    pub point2_m: Vector3<f64>,
}

/// A whole mechanism as read from a file.
#[derive(Clone, Debug, PartialEq)]
pub struct Description {
    /// The file it came from (for error messages).
    pub file: String,
    /// Links; index 0 is the ground (URDF root link, MJCF world).
    pub links: Vec<LinkDesc>,
    /// Joints, in document order.
    pub joints: Vec<JointDesc>,
    /// Loop closures.
    pub closures: Vec<ClosureDesc>,
    /// The actuated joint (URDF `<transmission>`, MJCF `<motor>`), if the file names one.
    pub input_joint: Option<usize>,
    /// Motor turns per link turn (URDF `mechanicalReduction`, MJCF `gear`); 1 if not given.
    pub transmission_ratio: f64,
    /// Gravity, world frame, m/s² (URDF: the ROS convention, −9.81 along z; MJCF:
    /// `<option gravity>`, default the same).
    pub gravity_m_s2: Vector3<f64>,
}

impl Description {
    /// An error located at a link.
    pub(crate) fn link_error(&self, link: usize, kind: ErrorKind) -> ImportError {
        ImportError {
            file: self.file.clone(),
            location: self
                .links
                .get(link)
                .map(|l| l.location.clone())
                .unwrap_or_default(),
            kind,
        }
    }

    /// An error located at a joint.
    pub(crate) fn joint_error(&self, joint: usize, kind: ErrorKind) -> ImportError {
        ImportError {
            file: self.file.clone(),
            location: self
                .joints
                .get(joint)
                .map(|j| j.location.clone())
                .unwrap_or_default(),
            kind,
        }
    }

    /// An error located at a closure.
    pub(crate) fn closure_error(&self, closure: usize, kind: ErrorKind) -> ImportError {
        ImportError {
            file: self.file.clone(),
            location: self
                .closures
                .get(closure)
                .map(|c| c.location.clone())
                .unwrap_or_default(),
            kind,
        }
    }

    /// An error about the whole file.
    pub(crate) fn file_error(&self, kind: ErrorKind) -> ImportError {
        ImportError {
            file: self.file.clone(),
            location: Location::default(),
            kind,
        }
    }
}

/// Checks that mass and inertia describe a real body: mass positive and finite, tensor
/// symmetric positive definite, principal moments obeying the triangle inequality.
///
/// # Errors
/// The first violated condition, with the values.
pub fn check_inertial(mass_kg: f64, inertia_kgm2: &Matrix3<f64>) -> Result<(), ErrorKind> {
    if !(mass_kg.is_finite() && mass_kg > 0.0) {
        return Err(ErrorKind::NonPositiveMass { mass_kg });
    }
    let mut principal = [f64::NAN; 3];
    if inertia_kgm2.iter().all(|v| v.is_finite()) {
        let sym = (inertia_kgm2 + inertia_kgm2.transpose()) * 0.5;
        let ev = sym.symmetric_eigenvalues();
        principal = [ev[0], ev[1], ev[2]];
        principal.sort_by(f64::total_cmp);
    }
    if !principal.iter().all(|p| p.is_finite() && *p > 0.0) {
        return Err(ErrorKind::InertiaNotPositiveDefinite {
            principal_kgm2: principal,
        });
    }
    // Sorted ascending, the only inequality that can fail is I0 + I1 >= I2. A planar lamina
    // meets it with equality, so allow round-off of the written digits.
    let [a, b, c] = principal;
    if a + b < c * (1.0 - 1e-9) {
        return Err(ErrorKind::TriangleInequality {
            principal_kgm2: principal,
        });
    }
    Ok(())
}

/// Helpers shared by the URDF and MJCF readers.
pub(crate) mod xml {
    use nalgebra::Vector3;
    use roxmltree::Node;

    use crate::error::{ErrorKind, ImportError, Location};

    #[cfg(test)]
    #[test]
    #[allow(clippy::unwrap_used)]
    fn positions_match_roxmltree() {
        forget_positions();
        let mut text = String::from("<a>\n");
        for i in 0..3000 {
            text.push_str(&format!(
                "<b n=\"é{i}\"/>{}",
                if i % 7 == 0 { "\n" } else { " " }
            ));
        }
        text.push_str("</a>");
        let doc = roxmltree::Document::parse(&text).unwrap();
        for node in doc.descendants().filter(roxmltree::Node::is_element) {
            let p = doc.text_pos_at(node.range().start);
            assert_eq!(text_pos(&text, node.range().start), (p.row, p.col));
        }
    }

    /// Bytes between two checkpoints of [`text_pos`].
    const CHECKPOINT_BYTES: usize = 4096;

    /// (byte offset, line, column) every [`CHECKPOINT_BYTES`] of one text.
    struct Checkpoints {
        text: (usize, usize),
        points: Vec<(usize, u32, u32)>,
    }

    std::thread_local! {
        static CHECKPOINTS: std::cell::RefCell<Option<Checkpoints>> =
            const { std::cell::RefCell::new(None) };
    }

    /// Drops the checkpoints of the previous document. Called when a parse starts: the
    /// checkpoints are keyed by the text's address, which a later text may reuse.
    pub(crate) fn forget_positions() {
        CHECKPOINTS.with(|cell| *cell.borrow_mut() = None);
    }

    /// Line and column (1-based, columns in characters, as roxmltree's `text_pos_at`) of a byte
    /// offset of `text`. roxmltree counts from the start of the text at every call, which makes
    /// locating every element of a large file quadratic; this counts from the nearest of
    /// checkpoints computed once per text.
    fn text_pos(text: &str, pos: usize) -> (u32, u32) {
        let pos = pos.min(text.len());
        let key = (text.as_ptr() as usize, text.len());
        CHECKPOINTS.with(|cell| {
            let mut slot = cell.borrow_mut();
            if slot.as_ref().is_none_or(|c| c.text != key) {
                let mut points = vec![(0, 1, 1)];
                let (mut line, mut col, mut next) = (1u32, 1u32, CHECKPOINT_BYTES);
                for (i, c) in text.char_indices() {
                    if i >= next {
                        points.push((i, line, col));
                        next = i + CHECKPOINT_BYTES;
                    }
                    if c == '\n' {
                        line += 1;
                        col = 1;
                    } else {
                        col += 1;
                    }
                }
                *slot = Some(Checkpoints { text: key, points });
            }
            let points = slot.as_ref().map_or(&[][..], |c| c.points.as_slice());
            let k = points.partition_point(|p| p.0 <= pos).saturating_sub(1);
            let (start, mut line, mut col) = points.get(k).copied().unwrap_or((0, 1, 1));
            for c in text.get(start..pos).unwrap_or_default().chars() {
                if c == '\n' {
                    line += 1;
                    col = 1;
                } else {
                    col += 1;
                }
            }
            (line, col)
        })
    }

    /// Location of an element: its start tag written with its name attribute, line, column.
    pub(crate) fn location(node: Node<'_, '_>) -> Location {
        let (row, col) = text_pos(node.document().input_text(), node.range().start);
        let tag = node.tag_name().name();
        let element = match node.attribute("name") {
            Some(name) => format!("<{tag} name=\"{name}\">"),
            None => {
                // An unnamed element (<origin>, <inertia>) is shown under its nearest named
                // ancestor so that the reader knows which joint or link is meant.
                let owner = node
                    .ancestors()
                    .skip(1)
                    .find(|a| a.attribute("name").is_some());
                match owner {
                    Some(a) if a.parent_element().is_some() => format!(
                        "<{} name=\"{}\">/<{tag}>",
                        a.tag_name().name(),
                        a.attribute("name").unwrap_or_default()
                    ),
                    _ => format!("<{tag}>"),
                }
            }
        };
        Location {
            element,
            line: row,
            column: col,
        }
    }

    /// Builds errors located at elements of one file.
    #[derive(Clone, Copy)]
    pub(crate) struct Ctx<'f> {
        pub(crate) file: &'f str,
    }

    impl Ctx<'_> {
        pub(crate) fn err(&self, node: Node<'_, '_>, kind: ErrorKind) -> ImportError {
            ImportError {
                file: self.file.to_owned(),
                location: location(node),
                kind,
            }
        }

        /// A required attribute.
        pub(crate) fn req<'a>(
            &self,
            node: Node<'a, '_>,
            name: &'static str,
        ) -> Result<&'a str, ImportError> {
            node.attribute(name)
                .ok_or_else(|| self.err(node, ErrorKind::MissingAttribute { name }))
        }

        /// A required child element.
        pub(crate) fn child<'a, 'i>(
            &self,
            node: Node<'a, 'i>,
            name: &'static str,
        ) -> Result<Node<'a, 'i>, ImportError> {
            first_child(node, name)
                .ok_or_else(|| self.err(node, ErrorKind::MissingElement { name }))
        }

        /// Whitespace-separated finite numbers, exactly `N` of them.
        pub(crate) fn numbers<const N: usize>(
            &self,
            node: Node<'_, '_>,
            attribute: &'static str,
            value: &str,
        ) -> Result<[f64; N], ImportError> {
            let bad = || {
                self.err(
                    node,
                    ErrorKind::BadValue {
                        attribute,
                        value: value.to_owned(),
                        expected: match N {
                            1 => "a finite number",
                            2 => "2 finite numbers",
                            3 => "3 finite numbers",
                            4 => "4 finite numbers",
                            6 => "6 finite numbers",
                            _ => "finite numbers",
                        },
                    },
                )
            };
            let mut out = [0.0; N];
            let mut it = value.split_whitespace();
            for slot in &mut out {
                let v: f64 = it.next().ok_or_else(bad)?.parse().map_err(|_| bad())?;
                if !v.is_finite() {
                    return Err(bad());
                }
                *slot = v;
            }
            if it.next().is_some() {
                return Err(bad());
            }
            Ok(out)
        }

        /// An optional attribute of `N` numbers.
        pub(crate) fn opt_numbers<const N: usize>(
            &self,
            node: Node<'_, '_>,
            attribute: &'static str,
        ) -> Result<Option<[f64; N]>, ImportError> {
            node.attribute(attribute)
                .map(|v| self.numbers::<N>(node, attribute, v))
                .transpose()
        }

        /// An optional single number with a default.
        pub(crate) fn number_or(
            &self,
            node: Node<'_, '_>,
            attribute: &'static str,
            default: f64,
        ) -> Result<f64, ImportError> {
            Ok(self
                .opt_numbers::<1>(node, attribute)?
                .map_or(default, |[v]| v))
        }

        /// An optional 3-vector with a default.
        pub(crate) fn vec3_or(
            &self,
            node: Node<'_, '_>,
            attribute: &'static str,
            default: [f64; 3],
        ) -> Result<Vector3<f64>, ImportError> {
            Ok(Vector3::from(
                self.opt_numbers::<3>(node, attribute)?.unwrap_or(default),
            ))
        }

        /// A unit axis from an attribute; the zero vector is refused.
        pub(crate) fn axis(
            &self,
            node: Node<'_, '_>,
            attribute: &'static str,
            default: [f64; 3],
        ) -> Result<Vector3<f64>, ImportError> {
            let v = self.vec3_or(node, attribute, default)?;
            let n = v.norm();
            if n <= 1e-12 {
                return Err(self.err(
                    node,
                    ErrorKind::BadValue {
                        attribute,
                        value: node.attribute(attribute).unwrap_or_default().to_owned(),
                        expected: "a non-zero axis",
                    },
                ));
            }
            Ok(v / n)
        }

        /// A non-negative finite number attribute with a default.
        pub(crate) fn non_negative_or(
            &self,
            node: Node<'_, '_>,
            attribute: &'static str,
            default: f64,
        ) -> Result<f64, ImportError> {
            let v = self.number_or(node, attribute, default)?;
            if v < 0.0 {
                return Err(self.err(
                    node,
                    ErrorKind::BadValue {
                        attribute,
                        value: node.attribute(attribute).unwrap_or_default().to_owned(),
                        expected: "a non-negative number",
                    },
                ));
            }
            Ok(v)
        }
    }

    /// First child element with this tag name.
    pub(crate) fn first_child<'a, 'i>(node: Node<'a, 'i>, name: &str) -> Option<Node<'a, 'i>> {
        node.children()
            .find(|c| c.is_element() && c.tag_name().name() == name)
    }

    /// Child elements with this tag name.
    pub(crate) fn children<'a, 'i: 'a>(
        node: Node<'a, 'i>,
        name: &'a str,
    ) -> impl Iterator<Item = Node<'a, 'i>> + 'a {
        node.children()
            .filter(move |c| c.is_element() && c.tag_name().name() == name)
    }
}
