#![doc = include_str!("../README.md")]

pub mod description;
pub mod error;
pub mod input;
pub mod mjcf;
pub mod planar;
pub mod urdf;
pub mod validate;

use std::path::Path;

pub use description::Description;
pub use error::{ErrorKind, ImportError, Location};
pub use planar::{Evaluation, InputRange, MAX_JOINTS, MAX_LOOPS, PlanarModel, Skeleton};

/// The two file formats, told apart by the root element.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// `<robot>`: URDF with the `<loop_closure>` extension.
    Urdf,
    /// `<mujoco>`: MJCF.
    Mjcf,
}

pub(crate) fn xml_error(file: &str, e: &roxmltree::Error) -> ImportError {
    let pos = e.pos();
    ImportError {
        file: file.to_owned(),
        location: Location {
            element: String::new(),
            line: pos.row,
            column: pos.col,
        },
        kind: ErrorKind::Xml {
            message: e.to_string(),
        },
    }
}

/// Parses a URDF or MJCF text (told apart by its root element) into a [`Description`].
/// `file` names the source in error messages.
///
/// # Errors
/// Malformed XML or any invalid or unsupported element (see [`ErrorKind`]).
pub fn parse_str(text: &str, file: &str) -> Result<(Format, Description), ImportError> {
    let doc = roxmltree::Document::parse(text).map_err(|e| xml_error(file, &e))?;
    description::xml::forget_positions();
    match doc.root_element().tag_name().name() {
        "robot" => Ok((Format::Urdf, urdf::parse(&doc, file)?)),
        "mujoco" => Ok((Format::Mjcf, mjcf::parse(&doc, file)?)),
        other => Err(ImportError {
            file: file.to_owned(),
            location: description::xml::location(doc.root_element()),
            kind: ErrorKind::UnknownFormat {
                root: other.to_owned(),
            },
        }),
    }
}

/// Builds the planar model from URDF or MJCF text.
///
/// # Errors
/// As [`parse_str`] and [`PlanarModel::from_description`].
pub fn load_str(text: &str, file: &str) -> Result<PlanarModel, ImportError> {
    let (_, desc) = parse_str(text, file)?;
    PlanarModel::from_description(&desc)
}

/// Reads a URDF or MJCF file and builds its planar model.
///
/// # Errors
/// The file cannot be read, or as [`load_str`].
pub fn load(path: impl AsRef<Path>) -> Result<PlanarModel, ImportError> {
    let path = path.as_ref();
    let file = path.display().to_string();
    let text = input::read_text(path, input::MAX_TEXT_BYTES).map_err(|e| ImportError {
        file: file.clone(),
        location: Location::default(),
        kind: ErrorKind::Io {
            message: e.to_string(),
        },
    })?;
    load_str(&text, &file)
}
