//! Bad mechanism files: each refused with the file, the element, its line and the reason, and
//! never a panic.
#![allow(missing_docs)]
#![cfg(test)]

mod common;

use common::example;
use prototype::{ErrorKind, ImportError};

fn thesis_urdf() -> String {
    std::fs::read_to_string(example("fourbar.urdf")).unwrap()
}

fn thesis_mjcf() -> String {
    std::fs::read_to_string(example("fourbar.xml")).unwrap()
}

/// Replaces exactly one occurrence.
fn edit(text: &str, from: &str, to: &str) -> String {
    assert_eq!(text.matches(from).count(), 1, "{from}");
    text.replacen(from, to, 1)
}

/// 1-based line of the first occurrence of `pattern`.
fn line_of(text: &str, pattern: &str) -> u32 {
    let at = text.find(pattern).unwrap();
    (text[..at].matches('\n').count() + 1) as u32
}

fn refuse(text: &str, file: &str) -> ImportError {
    match prototype::load_str(text, file) {
        Ok(_) => panic!("{file} was accepted"),
        Err(e) => {
            let msg = e.to_string();
            println!("{msg}");
            assert!(msg.starts_with(file), "{msg}");
            e
        }
    }
}

#[test]
fn unknown_joint_type_names_the_joint_and_its_line() {
    let text = edit(
        &thesis_urdf(),
        r#"<joint name="joint3" type="continuous">"#,
        r#"<joint name="joint3" type="hinge">"#,
    );
    let e = refuse(&text, "bad.urdf");
    assert_eq!(
        e.kind,
        ErrorKind::UnknownJointType {
            found: "hinge".to_owned()
        }
    );
    assert_eq!(e.location.element, r#"<joint name="joint3">"#);
    assert_eq!(e.location.line, line_of(&text, r#"<joint name="joint3""#));
    assert!(e.to_string().contains("unknown joint type \"hinge\""));
}

#[test]
fn floating_and_planar_joints_are_unsupported() {
    for ty in ["floating", "planar"] {
        let text = edit(
            &thesis_urdf(),
            r#"<joint name="joint2" type="continuous">"#,
            &format!(r#"<joint name="joint2" type="{ty}">"#),
        );
        let e = refuse(&text, "bad.urdf");
        assert_eq!(
            e.kind,
            ErrorKind::UnsupportedJointType {
                found: ty.to_owned()
            }
        );
        assert_eq!(e.location.line, line_of(&text, r#"<joint name="joint2""#));
    }
}

#[test]
fn moving_link_without_inertial_is_refused() {
    let text = thesis_urdf();
    let start = text.find(r#"<link name="link2">"#).unwrap();
    let a = start + text[start..].find("<inertial>").unwrap();
    let b = start + text[start..].find("</inertial>").unwrap() + "</inertial>".len();
    let text = format!("{}{}", &text[..a], &text[b..]);
    let e = refuse(&text, "bad.urdf");
    assert_eq!(
        e.kind,
        ErrorKind::MissingInertial {
            link: "link2".to_owned()
        }
    );
    assert_eq!(e.location.element, r#"<link name="link2">"#);
    assert_eq!(e.location.line, line_of(&text, r#"<link name="link2">"#));
}

#[test]
fn inertial_without_mass_or_inertia_is_refused() {
    let text = edit(&thesis_urdf(), r#"<mass value="0.166"/>"#, "");
    let e = refuse(&text, "bad.urdf");
    assert_eq!(e.kind, ErrorKind::MissingElement { name: "mass" });
    assert!(e.location.element.starts_with(r#"<link name="link2">"#));
    let text = edit(
        &thesis_urdf(),
        r#"iyy="4.3985e-4" iyz="0" izz="4.63e-4""#,
        r#"iyy="4.3985e-4" iyz="0""#,
    );
    let e = refuse(&text, "bad.urdf");
    assert_eq!(e.kind, ErrorKind::MissingAttribute { name: "izz" });
    assert_eq!(e.location.element, r#"<link name="link2">/<inertia>"#);
}

#[test]
fn non_positive_mass_is_refused() {
    let text = edit(
        &thesis_urdf(),
        r#"<mass value="0.166"/>"#,
        r#"<mass value="-0.166"/>"#,
    );
    let e = refuse(&text, "bad.urdf");
    assert_eq!(e.kind, ErrorKind::NonPositiveMass { mass_kg: -0.166 });
    assert_eq!(e.location.line, line_of(&text, r#"<mass value="-0.166"/>"#));
}

#[test]
fn inertia_not_positive_definite_is_refused() {
    let text = edit(&thesis_urdf(), r#"izz="4.63e-4""#, r#"izz="-4.63e-4""#);
    let e = refuse(&text, "bad.urdf");
    match e.kind {
        ErrorKind::InertiaNotPositiveDefinite { principal_kgm2 } => {
            assert!((principal_kgm2[0] + 4.63e-4).abs() < 1e-15)
        }
        k => panic!("{k:?}"),
    }
    assert_eq!(e.location.line, line_of(&text, r#"izz="-4.63e-4""#));
    // Large products of inertia make a symmetric tensor indefinite too.
    let text = edit(
        &thesis_urdf(),
        r#"<inertia ixx="4.63e-5" ixy="0""#,
        r#"<inertia ixx="4.63e-5" ixy="3e-4""#,
    );
    assert!(matches!(
        refuse(&text, "bad.urdf").kind,
        ErrorKind::InertiaNotPositiveDefinite { .. }
    ));
}

#[test]
fn triangle_inequality_violation_is_refused() {
    // Ixx + Iyy = 2e-5 < Izz = 4.63e-4: no real body.
    let text = edit(
        &thesis_urdf(),
        r#"ixx="4.63e-5" ixy="0" ixz="0" iyy="4.3985e-4""#,
        r#"ixx="1e-5" ixy="0" ixz="0" iyy="1e-5""#,
    );
    let e = refuse(&text, "bad.urdf");
    assert_eq!(
        e.kind,
        ErrorKind::TriangleInequality {
            principal_kgm2: [1e-5, 1e-5, 4.63e-4]
        }
    );
    assert!(e.to_string().contains("triangle inequality"));
}

#[test]
fn axis_off_the_plane_is_refused() {
    let text = thesis_urdf();
    let j3 = text.find(r#"<joint name="joint3""#).unwrap();
    let at = j3 + text[j3..].find(r#"<axis xyz="0 0 1"/>"#).unwrap();
    let tilted = format!("{}<axis xyz=\"0 1 0\"/>{}", &text[..at], &text[at + 19..]);
    let e = refuse(&tilted, "bad.urdf");
    match e.kind {
        // The axis is reported in the world frame: joint3's frame is turned about z.
        ErrorKind::NotPlanar { axis, normal } => {
            assert_eq!(normal, [0.0, 0.0, 1.0]);
            assert!(axis[2].abs() < 1e-15 && (axis[0].hypot(axis[1]) - 1.0).abs() < 1e-15);
        }
        k => panic!("{k:?}"),
    }
    assert_eq!(e.location.element, r#"<joint name="joint3">"#);
    assert_eq!(e.location.line, line_of(&tilted, r#"<joint name="joint3""#));
    // A joint frame tilted by 0.1 rad about x tilts the axis with it.
    let text = edit(
        &text,
        r#"<origin xyz="0.06858 0 0.006" rpy="0 0 2.6287897014942664"/>"#,
        r#"<origin xyz="0.06858 0 0.006" rpy="0.1 0 2.6287897014942664"/>"#,
    );
    let e = refuse(&text, "bad.urdf");
    assert!(matches!(e.kind, ErrorKind::NotPlanar { .. }));
    assert_eq!(e.location.element, r#"<joint name="joint2">"#);
}

#[test]
fn loop_that_cannot_close_is_refused() {
    // Link 3 shortened to 10 mm: the pin C can never reach link 2's end.
    let text = edit(
        &thesis_urdf(),
        r#"<child_origin xyz="0.1143 0 0"/>"#,
        r#"<child_origin xyz="0.01 0 0"/>"#,
    );
    let e = refuse(&text, "bad.urdf");
    match e.kind {
        ErrorKind::LoopCannotClose { input, residual_m } => {
            assert_eq!(input, 0.0);
            assert!(residual_m > 1e-3, "{residual_m}");
        }
        k => panic!("{k:?}"),
    }
    assert_eq!(e.location.element, r#"<loop_closure name="pin_c">"#);
    assert_eq!(e.location.line, line_of(&text, "<loop_closure name="));
}

#[test]
fn loop_that_closes_only_on_part_of_the_turn_needs_limits() {
    // MJCF closes the loop where the file has it, but with link 1 lengthened to 0.14 m (link 3
    // then 0.175 m: 0.14 + 0.175 > 2 x 0.149, not Grashof) the crank no longer turns fully, so
    // continuation over the turn must stop.
    let text = edit(
        &thesis_mjcf(),
        r#"<body name="link2" pos="0.06858 0 0.006""#,
        r#"<body name="link2" pos="0.14 0 0.006""#,
    );
    let e = refuse(&text, "bad.xml");
    match e.kind {
        ErrorKind::LoopCannotClose { input, .. } => assert!(input > 0.0 && input < 6.3),
        k => panic!("{k:?}"),
    }
    assert_eq!(e.location.element, r#"<connect name="pin_c">"#);
    assert!(e.to_string().contains("give the input joint limits"));
    // Given a range inside the part where it closes, the same mechanism is accepted.
    let limited = edit(
        &text,
        r#"<joint name="joint1" type="hinge" pos="0 0 0" axis="0 0 1"/>"#,
        r#"<joint name="joint1" type="hinge" pos="0 0 0" axis="0 0 1" range="-0.3 0.3"/>"#,
    );
    let m = prototype::load_str(&limited, "ok.xml").unwrap();
    assert!(m.evaluate(0.2, 1.0).is_ok());
    assert!(m.evaluate(0.5, 1.0).is_err());
}

#[test]
fn more_than_one_degree_of_freedom_is_refused() {
    let text = thesis_urdf();
    let a = text.find("<loop_closure name=").unwrap();
    let b = text.find("</loop_closure>").unwrap() + "</loop_closure>".len();
    let open = format!("{}{}", &text[..a], &text[b..]);
    let e = refuse(&open, "bad.urdf");
    assert_eq!(e.kind, ErrorKind::UnsupportedDof { dof: 3 });
    assert!(e.to_string().contains("3 degrees of freedom"));
}

#[test]
fn malformed_xml_gives_the_line() {
    let text = edit(
        &thesis_urdf(),
        r#"<mass value="0.166"/>"#,
        r#"<mass value="0.166">"#,
    );
    let e = refuse(&text, "bad.urdf");
    assert!(matches!(e.kind, ErrorKind::Xml { .. }), "{:?}", e.kind);
    assert!(e.location.line > line_of(&text, r#"<mass value="0.166">"#) - 1);
    let e = refuse("<robot name='x'><link name='a'>", "cut.urdf");
    assert!(matches!(e.kind, ErrorKind::Xml { .. }));
    assert_eq!(e.location.line, 1);
}

#[test]
fn bad_numbers_and_references_are_refused() {
    let text = edit(
        &thesis_urdf(),
        r#"<origin xyz="-0.149225 0 0.012""#,
        r#"<origin xyz="-0.149225 zero 0.012""#,
    );
    let e = refuse(&text, "bad.urdf");
    assert!(matches!(
        e.kind,
        ErrorKind::BadValue {
            attribute: "xyz",
            ..
        }
    ));
    assert_eq!(e.location.element, r#"<joint name="joint3">/<origin>"#);
    let text = edit(
        &thesis_urdf(),
        r#"<child link="link3"/>
    <parent_origin"#,
        r#"<child link="link4"/>
    <parent_origin"#,
    );
    let e = refuse(&text, "bad.urdf");
    assert_eq!(
        e.kind,
        ErrorKind::UnknownName {
            name: "link4".to_owned()
        }
    );
    let text = edit(
        &thesis_urdf(),
        "<mechanicalReduction>4<",
        "<mechanicalReduction>-4<",
    );
    assert!(matches!(
        refuse(&text, "bad.urdf").kind,
        ErrorKind::BadValue {
            attribute: "mechanicalReduction",
            ..
        }
    ));
}

#[test]
fn links_that_are_not_one_tree_are_refused() {
    // joint3's parent removed from the tree: link "stray" becomes a second root.
    let text = edit(
        &thesis_urdf(),
        r#"<link name="base">"#,
        r#"<link name="stray"/>
  <link name="base">"#,
    );
    let e = refuse(&text, "bad.urdf");
    assert!(matches!(e.kind, ErrorKind::BadTree { .. }));
    assert!(e.to_string().contains("stray"));
    let text = edit(
        &thesis_urdf(),
        r#"<link name="link3">"#,
        r#"<link name="link2">"#,
    );
    assert!(matches!(
        refuse(&text, "bad.urdf").kind,
        ErrorKind::DuplicateName { .. }
    ));
    let e = refuse("<sdf version='1.6'/>", "model.sdf");
    assert_eq!(
        e.kind,
        ErrorKind::UnknownFormat {
            root: "sdf".to_owned()
        }
    );
}

#[test]
fn mjcf_errors_are_located_too() {
    let text = edit(
        &thesis_mjcf(),
        r#"<joint name="joint3" type="hinge""#,
        r#"<joint name="joint3" type="ball""#,
    );
    let e = refuse(&text, "bad.xml");
    assert_eq!(
        e.kind,
        ErrorKind::UnsupportedJointType {
            found: "ball".to_owned()
        }
    );
    assert_eq!(e.location.line, line_of(&text, r#"<joint name="joint3""#));
    let text = edit(
        &thesis_mjcf(),
        r#"<joint name="joint3" type="hinge""#,
        r#"<joint name="joint3" type="screw""#,
    );
    assert!(matches!(
        refuse(&text, "bad.xml").kind,
        ErrorKind::UnknownJointType { .. }
    ));
    let text = edit(
        &thesis_mjcf(),
        r#"<connect name="pin_c" body1="link2" body2="link3" anchor="0.149225 0 0"/>"#,
        r#"<weld name="pin_c" body1="link2" body2="link3"/>"#,
    );
    let e = refuse(&text, "bad.xml");
    assert!(matches!(e.kind, ErrorKind::Unsupported { .. }));
    assert_eq!(e.location.element, r#"<weld name="pin_c">"#);
    let text = edit(
        &thesis_mjcf(),
        r#"<inertial pos="0.0746125 0 0" mass="0.166" diaginertia="4.63e-5 4.3985e-4 4.63e-4"/>"#,
        "",
    );
    assert_eq!(
        refuse(&text, "bad.xml").kind,
        ErrorKind::MissingInertial {
            link: "link2".to_owned()
        }
    );
    let text = edit(
        &thesis_mjcf(),
        r#"diaginertia="4.63e-5 4.3985e-4 4.63e-4""#,
        r#"diaginertia="1e-5 1e-5 4.63e-4""#,
    );
    assert!(matches!(
        refuse(&text, "bad.xml").kind,
        ErrorKind::TriangleInequality { .. }
    ));
    let text = edit(
        &thesis_mjcf(),
        r#"<joint name="joint2" type="hinge" axis="0 0 1"/>"#,
        r#"<joint name="joint2" type="hinge" axis="1 0 0"/>"#,
    );
    assert!(matches!(
        refuse(&text, "bad.xml").kind,
        ErrorKind::NotPlanar { .. }
    ));
    let text = edit(
        &thesis_mjcf(),
        r#"<joint name="joint2" type="hinge" axis="0 0 1"/>"#,
        r#"<joint name="joint2" type="hinge" axis="0 0 1"/><joint name="extra"/>"#,
    );
    assert!(matches!(
        refuse(&text, "bad.xml").kind,
        ErrorKind::Unsupported { .. }
    ));
}

#[test]
fn too_many_joints_are_refused() {
    // A serial chain of six hinges with no loop: more movable joints than the buffers hold.
    let mut body = String::new();
    for i in 0..6 {
        body.push_str(&format!(
            r#"<body name="b{i}" pos="0.1 0 0"><joint name="j{i}"/><inertial pos="0.05 0 0" mass="0.1" diaginertia="1e-5 1e-4 1e-4"/>"#
        ));
    }
    body.push_str(&"</body>".repeat(6));
    let text = format!("<mujoco><worldbody>{body}</worldbody></mujoco>");
    let e = refuse(&text, "chain.xml");
    assert_eq!(
        e.kind,
        ErrorKind::TooLarge {
            what: "movable joints",
            found: 6,
            max: prototype::MAX_JOINTS
        }
    );
}

#[test]
fn missing_file_is_an_io_error() {
    let e = prototype::load("/nonexistent/robot.urdf").unwrap_err();
    assert!(matches!(e.kind, ErrorKind::Io { .. }));
    assert!(e.to_string().starts_with("/nonexistent/robot.urdf"));
}

#[test]
fn mutated_files_never_panic() {
    // Byte-level corruption of both examples: every outcome must be Ok or Err.
    let mut seed = 0x1234_5678_9abc_def1u64;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    let sources = [thesis_urdf(), thesis_mjcf()];
    let junk = ["", "0", "-", "1e308", "nan", "<", "\"", "9", " ", "inf"];
    for i in 0..80 {
        let src = &sources[i % 2];
        let mut bytes = src.clone().into_bytes();
        let at = (next() as usize) % bytes.len();
        let len = 1 + (next() as usize) % 6;
        let end = (at + len).min(bytes.len());
        let rep = junk[(next() as usize) % junk.len()];
        bytes.splice(at..end, rep.bytes());
        if let Ok(text) = String::from_utf8(bytes) {
            let _ = prototype::load_str(&text, "mutated");
        }
    }
}

#[test]
fn gravity_in_the_plane_of_motion_is_refused() {
    // The model has no potential term: the thesis robot stood up (housing turned 90° about x,
    // joint axes horizontal, gravity −z in URDF) must be refused, not simulated weightless.
    let text = edit(
        &thesis_urdf(),
        r#"<origin xyz="0 0 0.05" rpy="0 0 0"/>"#,
        r#"<origin xyz="0 0 0.05" rpy="1.5707963267948966 0 0"/>"#,
    );
    let e = refuse(&text, "vertical.urdf");
    match &e.kind {
        ErrorKind::Unsupported { what } => assert!(what.contains("gravity"), "{what}"),
        k => panic!("{k:?}"),
    }
    let standing = edit(
        &thesis_mjcf(),
        r#"<body name="base">"#,
        r#"<body name="base" euler="1.5707963267948966 0 0">"#,
    );
    assert!(matches!(
        refuse(&standing, "vertical.xml").kind,
        ErrorKind::Unsupported { .. }
    ));
    // Without gravity any plane will do, with the same dynamics.
    let weightless = edit(
        &standing,
        r#"<option gravity="0 0 -9.81"/>"#,
        r#"<option gravity="0 0 0"/>"#,
    );
    let m = prototype::load_str(&weightless, "zero-g.xml").unwrap();
    let flat = prototype::load(example("fourbar.xml")).unwrap();
    for th in [0.7, 2.9] {
        let (a, b) = (
            m.evaluate(th, 2.0).unwrap().reduced,
            flat.evaluate(th, 2.0).unwrap().reduced,
        );
        assert!((a.mass_kgm2 - b.mass_kgm2).abs() < 1e-15, "{a:?} {b:?}");
        assert!((a.bias_nm - b.bias_nm).abs() < 1e-15, "{a:?} {b:?}");
    }
}

#[test]
fn parallel_singularity_is_refused() {
    // Link 2 turned to point back along the ground line: B, C and P collinear, links 2 and 3
    // aligned, the closure Jacobian of the dependent joints singular.
    let text = edit(
        &thesis_mjcf(),
        r#"euler="0 0 2.6287897014942664""#,
        r#"euler="0 0 3.141592653589793""#,
    );
    let text = edit(
        &text,
        r#"euler="0 0 0.6951930998290507""#,
        r#"euler="0 0 0""#,
    );
    let e = refuse(&text, "toggle.xml");
    assert_eq!(e.kind, ErrorKind::ParallelSingularity { input: 0.0 });
    assert_eq!(e.location.element, r#"<joint name="joint1">"#);
}
