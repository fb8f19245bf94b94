//! The one error type of the crate: what went wrong, in which file, at which element and line.
//!
//! A mechanism file is written by a person or exported by a CAD tool; the message must let its
//! author find and fix the problem without reading this crate, so every error names the file,
//! the element (`<joint name="j3">`), its line and column as roxmltree reports them, and the
//! offending values.

use std::fmt;

/// A message with every over-long word cut to something readable: a number written with
/// hundreds of digits (`1e308` as `{}` prints it) in exponent form, any other word longer than
/// [`MAX_WORD`] characters cut with its length, so that a 50 MB value in a file gives a line,
/// not 50 MB of output.
#[must_use]
pub fn readable(message: &str) -> String {
    let mut out = String::with_capacity(message.len().min(4 * MAX_WORD));
    for (i, word) in message.split(' ').enumerate() {
        if i > 0 {
            out.push(' ');
        }
        let chars = word.chars().count();
        // A number may sit in punctuation: "(0.000…01" or "1e308,".
        let core = word.trim_end_matches(|c: char| !c.is_ascii_alphanumeric());
        let lead = core.len()
            - core
                .trim_start_matches(['(', '[', '{', '"', '\'', '='])
                .len();
        if chars > 24
            && let Ok(v) = core[lead..].parse::<f64>()
        {
            out.push_str(&core[..lead]);
            out.push_str(&format!("{v:e}"));
            out.push_str(&word[core.len()..]);
        } else if chars > MAX_WORD {
            out.extend(word.chars().take(MAX_WORD / 2));
            out.push_str(&format!("…({chars} characters)"));
        } else {
            out.push_str(word);
        }
    }
    out
}

/// Longest word [`readable`] leaves whole.
pub const MAX_WORD: usize = 80;

#[cfg(test)]
mod readable_tests {
    use super::readable;

    #[test]
    fn long_words_are_cut_and_long_numbers_get_an_exponent() {
        let huge = format!("{}", 1e308_f64);
        assert_eq!(readable(&format!("got {huge},")), "got 1e308,");
        let s = readable(&format!("variant `{}` x", "a".repeat(50_000_000)));
        assert!(s.len() < 100, "{s}");
        assert!(s.ends_with("…(50000002 characters) x"), "{s}");
        assert_eq!(readable("must be > 0 s, got -1"), "must be > 0 s, got -1");
        let tiny = 3.0 / 1e308_f64;
        assert_eq!(
            readable(&format!("({tiny} periods)")),
            format!("({tiny:e} periods)")
        );
    }
}

/// Where in the file an error was found.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct Location {
    /// The element, written as in the file with its identifying attribute (`<joint name="j3">`);
    /// empty when the error concerns the whole file.
    pub element: String,
    /// 1-based line of the element's start tag; 0 when unknown.
    pub line: u32,
    /// 1-based column of the element's start tag; 0 when unknown.
    pub column: u32,
}

/// Why a mechanism file was refused. Variants carry the offending values.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ErrorKind {
    /// The file could not be read.
    #[error("cannot read the file: {message}")]
    Io {
        /// The operating system's message.
        message: String,
    },
    /// The file is not well-formed XML.
    #[error("malformed XML: {message}")]
    Xml {
        /// roxmltree's message.
        message: String,
    },
    /// The root element is neither `<robot>` (URDF) nor `<mujoco>` (MJCF).
    #[error("root element <{root}> is neither <robot> (URDF) nor <mujoco> (MJCF)")]
    UnknownFormat {
        /// The root element's name.
        root: String,
    },
    /// A joint type this crate does not know at all.
    #[error(
        "unknown joint type \"{found}\" (URDF: revolute, continuous, prismatic, fixed; MJCF: \
         hinge, slide)"
    )]
    UnknownJointType {
        /// The type as written.
        found: String,
    },
    /// A joint type that exists in the format but has no place in a planar one-DOF closed chain
    /// (floating, planar, ball, free).
    #[error("joint type \"{found}\" cannot be part of a planar one-degree-of-freedom chain")]
    UnsupportedJointType {
        /// The type as written.
        found: String,
    },
    /// A feature of the format this importer does not implement; refused rather than ignored
    /// because ignoring it would change the model silently.
    #[error("not supported: {what}")]
    Unsupported {
        /// What is not supported and what to do instead.
        what: String,
    },
    /// A required child element is absent.
    #[error("missing required element <{name}>")]
    MissingElement {
        /// The element's name.
        name: &'static str,
    },
    /// A required attribute is absent.
    #[error("missing required attribute \"{name}\"")]
    MissingAttribute {
        /// The attribute's name.
        name: &'static str,
    },
    /// An attribute's value could not be read or is out of its domain.
    #[error(
        "attribute \"{attribute}\" = \"{}\": expected {expected}",
        readable(value)
    )]
    BadValue {
        /// The attribute's name.
        attribute: &'static str,
        /// The value as written.
        value: String,
        /// What was expected.
        expected: &'static str,
    },
    /// Two links, bodies, joints or sites share a name.
    #[error("the name \"{}\" is used twice", readable(name))]
    DuplicateName {
        /// The name.
        name: String,
    },
    /// A reference to a link, body, joint or site that does not exist.
    #[error("refers to \"{}\", which does not exist", readable(name))]
    UnknownName {
        /// The name referred to.
        name: String,
    },
    /// The links and joints do not form one tree rooted at the ground.
    #[error("the joints do not form a tree: {reason}")]
    BadTree {
        /// What is wrong.
        reason: String,
    },
    /// A moving link has no inertial properties.
    #[error("moving link \"{link}\" has no inertial properties (mass, centre of mass, inertia)")]
    MissingInertial {
        /// The link or body.
        link: String,
    },
    /// Mass zero, negative or not finite.
    #[error("mass {mass_kg} kg is not positive and finite")]
    NonPositiveMass {
        /// The mass as written, kg.
        mass_kg: f64,
    },
    /// The inertia tensor has an eigenvalue ≤ 0 (or is not finite).
    #[error(
        "inertia tensor is not positive definite: principal moments {} kg·m²",
        V3(principal_kgm2)
    )]
    InertiaNotPositiveDefinite {
        /// Its eigenvalues (principal moments), kg·m², ascending.
        principal_kgm2: [f64; 3],
    },
    /// The principal moments violate the triangle inequality (I_a + I_b ≥ I_c): no real mass
    /// distribution has this tensor.
    #[error(
        "principal moments {} kg·m² violate the triangle inequality I_a + I_b >= I_c: no \
         physical body has this inertia",
        V3(principal_kgm2)
    )]
    TriangleInequality {
        /// The principal moments, kg·m², ascending.
        principal_kgm2: [f64; 3],
    },
    /// A joint axis is not perpendicular to the plane of motion (revolute axes must be parallel
    /// to its normal, prismatic axes perpendicular to it).
    #[error(
        "joint axis {} is not perpendicular to the plane of motion with normal {} (revolute axes \
         must be parallel to the normal, prismatic axes in the plane)",
        V3(axis),
        V3(normal)
    )]
    NotPlanar {
        /// The joint axis in the world frame at the file's configuration.
        axis: [f64; 3],
        /// The plane normal (the input joint's axis, or the first revolute joint's).
        normal: [f64; 3],
    },
    /// The mechanism has no revolute joint to define the plane of motion.
    #[error("the mechanism has no revolute joint, so it defines no plane of motion")]
    NoPlane,
    /// The chain cannot be assembled (Newton on the closure equations fails) at this input
    /// position.
    #[error(
        "the loop cannot close at input position {input}: closure residual {residual_m} m after \
         Newton (link lengths incompatible, or the input range passes a dead point; give the \
         input joint limits inside the range where the chain assembles)"
    )]
    LoopCannotClose {
        /// Input coordinate where closure failed, rad or m.
        input: f64,
        /// Closure residual left, m.
        residual_m: f64,
    },
    /// The closure Jacobian with respect to the dependent joints is singular (a parallel
    /// singularity, where the chain can move with the input locked).
    #[error(
        "parallel singularity at input position {input}: the closure Jacobian of the dependent \
         joints is singular there"
    )]
    ParallelSingularity {
        /// Input coordinate, rad or m.
        input: f64,
    },
    /// After a full turn of the input the chain does not come back to its starting assembly.
    #[error(
        "after a full turn of the input the chain does not return to its starting assembly \
         (mismatch {mismatch}); give the input joint limits"
    )]
    NotPeriodic {
        /// Largest difference in a dependent coordinate after one turn (modulo 2π for
        /// revolute joints).
        mismatch: f64,
    },
    /// Degrees of freedom (movable joints − 2 × loop closures) other than the one supported.
    #[error(
        "the mechanism has {dof} degrees of freedom (movable joints - 2 x loop closures); only 1 \
         is supported"
    )]
    UnsupportedDof {
        /// The mobility found.
        dof: i64,
    },
    /// More movable joints or loops than the fixed-size evaluation buffers hold.
    #[error("{found} {what}; at most {max} are supported")]
    TooLarge {
        /// What there is too much of.
        what: &'static str,
        /// How many the file has.
        found: usize,
        /// How many are supported.
        max: usize,
    },
}

/// A refused mechanism file: file, element, line and reason.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{file}{location}: {kind}")]
pub struct ImportError {
    /// The file's path as given.
    pub file: String,
    /// Element and line.
    pub location: Location,
    /// The reason.
    pub kind: ErrorKind,
}

/// A vector printed as `(x, y, z)`.
struct V3<'a>(&'a [f64; 3]);

impl fmt::Display for V3<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let [x, y, z] = self.0;
        write!(f, "({x}, {y}, {z})")
    }
}

impl fmt::Display for Location {
    /// `:line:column: element`, each part only when known (what follows a file name).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line > 0 {
            write!(f, ":{}:{}", self.line, self.column)?;
        }
        if !self.element.is_empty() {
            write!(f, ": {}", self.element)?;
        }
        Ok(())
    }
}
