//! The imported thesis robot (examples/fourbar.urdf, .xml) against two independent models:
//! the closed-form absolute-angle model of `common` and fourbar-core's hand-derived
//! `FourBarModel` (relative angles, eq 2.50–2.64 corrected).
#![allow(missing_docs)]
#![cfg(test)]

mod common;

use std::f64::consts::{PI, TAU};

use common::*;
use fourbar_core::{FourBarModel, Model};
use prototype::PlanarModel;
use prototype::validate::{ValidateOptions, against_thesis_robot};

fn urdf() -> PlanarModel {
    prototype::load(example("fourbar.urdf")).unwrap()
}

fn mjcf() -> PlanarModel {
    prototype::load(example("fourbar.xml")).unwrap()
}

/// Deterministic xorshift so the random states are the same on every run.
struct Rng(u64);
impl Rng {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// Largest |F̄/θ̇1²| over a turn: the scale against which F̄ errors are relative (F̄ crosses
/// zero, where a pointwise relative error means nothing).
fn bias_scale() -> f64 {
    (0..720)
        .map(|i| hand(i as f64 * TAU / 720.0).bias_per_rate2.abs())
        .fold(0.0, f64::max)
}

fn wrap(a: f64) -> f64 {
    a - TAU * (a / TAU).round()
}

#[test]
fn five_subassemblies_become_three_moving_bodies() {
    let m = urdf();
    assert_eq!(m.joint_count(), 3);
    assert_eq!(m.joint_name(m.input_joint()), Some("joint1"));
    assert_eq!(m.transmission_ratio(), 4.0);
    assert_eq!(m.plane_normal(), [0.0, 0.0, 1.0]);
    let expect = [("joint1", M1, I1), ("joint2", M2, I2), ("joint3", M3, I3)];
    for (name, mass, inertia) in expect {
        let i = m.joint_index(name).unwrap();
        assert_eq!(m.body_mass_kg(i), Some(mass));
        // Izz survives the rotations of the inertial frames to round-off.
        assert!(
            (m.body_inertia_kgm2(i).unwrap() - inertia).abs() < 1e-18,
            "{name}"
        );
    }
    // No parallel singularity over the turn: |sin| of the link 2–3 angle stays well above 0.
    assert!(m.min_conditioning() > 0.3, "{}", m.min_conditioning());
}

#[test]
fn reduced_dynamics_match_the_closed_form_at_random_states() {
    let m = urdf();
    let scale = bias_scale();
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let (mut worst_m, mut worst_f) = (0.0f64, 0.0f64);
    for _ in 0..3000 {
        let th = rng.uniform(-20.0, 20.0);
        let w = rng.uniform(-40.0, 40.0);
        let r = m.reduced(th, w).unwrap();
        let h = hand(th);
        let em = (r.mass_kgm2 - h.mass).abs() / h.mass;
        let ef = (r.bias_nm - h.bias_per_rate2 * w * w).abs() / (scale * w * w).max(1e-300);
        worst_m = worst_m.max(em);
        worst_f = worst_f.max(ef);
        assert_eq!(r.friction_nm, 0.0);
    }
    println!("closed form: worst relative M̄ {worst_m:e}, F̄ {worst_f:e}");
    assert!(worst_m < 1e-12, "{worst_m:e}");
    assert!(worst_f < 1e-12, "{worst_f:e}");
}

#[test]
fn reduced_dynamics_match_fourbar_core_at_random_states() {
    let m = urdf();
    let hand_model = FourBarModel::thesis();
    let scale = bias_scale();
    let mut rng = Rng(0x2545_f491_4f6c_dd1d);
    let (mut worst_m, mut worst_f) = (0.0f64, 0.0f64);
    for _ in 0..3000 {
        let th = rng.uniform(-20.0, 20.0);
        let w = rng.uniform(-40.0, 40.0);
        let a = m.reduced(th, w).unwrap();
        let b = hand_model.reduced(th, w).unwrap();
        worst_m = worst_m.max((a.mass_kgm2 - b.mass_kgm2).abs() / b.mass_kgm2);
        worst_f = worst_f.max((a.bias_nm - b.bias_nm).abs() / (scale * w * w).max(1e-300));
    }
    println!("FourBarModel: worst relative M̄ {worst_m:e}, F̄ {worst_f:e}");
    assert!(worst_m < 1e-12, "{worst_m:e}");
    assert!(worst_f < 1e-12, "{worst_f:e}");
    assert_eq!(m.transmission_ratio(), hand_model.transmission_ratio());
}

#[test]
fn torque_along_the_thesis_cycle_matches_fourbar_core_to_1e9() {
    let m = urdf();
    let report = against_thesis_robot(&m, &ValidateOptions::default()).unwrap();
    println!(
        "thesis cycle: peak imported {} N·m, hand {} N·m, max |diff| {:e} N·m at {} s",
        report.peak_imported_nm, report.peak_hand_nm, report.max_abs_difference_nm, report.at_t_s
    );
    assert_eq!(report.samples.len(), 3001);
    assert!(report.passed());
    assert!(report.max_abs_difference_nm < 1e-9);
    // The cycle moves the robot: peaks far above the difference (tenths of N·m link side).
    assert!(report.peak_hand_nm > 0.05, "{}", report.peak_hand_nm);
}

#[test]
fn torque_along_the_thesis_cycle_matches_the_closed_form() {
    let m = urdf();
    let mut worst = 0.0f64;
    for i in 0..=3000 {
        let (th, w, a) = thesis_cycle(i as f64 * 1e-3);
        let h = hand(th);
        let tau_hand = h.mass * a + h.bias_per_rate2 * w * w;
        let tau = m.inverse_dynamics(th, w, a).unwrap();
        worst = worst.max((tau - tau_hand).abs());
    }
    println!("closed form along the cycle: max |diff| {worst:e} N·m");
    assert!(worst < 1e-9, "{worst:e}");
}

#[test]
fn positions_stay_on_the_up_branch_over_the_whole_turn() {
    let m = urdf();
    let (j2, j3) = (
        m.joint_index("joint2").unwrap(),
        m.joint_index("joint3").unwrap(),
    );
    let h0 = hand(0.0);
    let mut worst_residual = 0.0f64;
    let mut worst_angle = 0.0f64;
    for i in -1440..=1440 {
        let th = i as f64 * TAU / 720.0 + 1e-3;
        let ev = m.evaluate(th, 1.0).unwrap();
        let h = hand(th);
        // θ3 ∈ (0, π): C above the ground line.
        assert!(h.theta3 > 0.0 && h.theta3 < PI);
        let e2 = wrap(ev.positions[j2] - (h.phi2 - th - h0.phi2));
        let e3 = wrap(ev.positions[j3] - (h.theta3 - h0.theta3));
        worst_angle = worst_angle.max(e2.abs()).max(e3.abs());
        // Velocity ratios too: dφ2/dθ1 = 1 + dθ2/dθ1.
        assert!((ev.velocity_ratios[j2] + 1.0 - h.w2).abs() < 1e-12);
        assert!((ev.velocity_ratios[j3] - h.w3).abs() < 1e-12);
        worst_residual = worst_residual.max(ev.closure_residual_m);
        assert!(ev.newton_iterations <= 3, "{}", ev.newton_iterations);
    }
    println!("worst angle error {worst_angle:e} rad, closure residual {worst_residual:e} m");
    assert!(worst_angle < 1e-13);
    assert!(worst_residual < 1e-15); // a few ulps of 0.2 m
}

#[test]
fn bias_is_half_the_derivative_of_the_reduced_inertia() {
    // F̄ = ½ dM̄/dθ1 θ̇1² (one coordinate, no potential): independent of the acceleration
    // analysis. Central differences with h = 1e-5 are accurate to ~1e-9 relative.
    let m = urdf();
    let h = 1e-5;
    let scale = bias_scale();
    for i in 0..97 {
        let th = -3.0 + i as f64 * 0.0671;
        let dm = (m.reduced(th + h, 0.0).unwrap().mass_kgm2
            - m.reduced(th - h, 0.0).unwrap().mass_kgm2)
            / (2.0 * h);
        let f = m.reduced(th, 1.0).unwrap().bias_nm;
        assert!(
            (f - 0.5 * dm).abs() < 1e-8 * scale,
            "θ1 = {th}: {f} vs {}",
            0.5 * dm
        );
    }
}

#[test]
fn power_balance_along_the_cycle() {
    // τ θ̇1 = d/dt(½ M̄ θ̇1²): integrate the power by Simpson's rule over the first half of
    // the move (to peak speed) and compare with the kinetic energy there.
    let m = urdf();
    let n = 2500; // even
    let dt = 0.25 / n as f64;
    let mut work = 0.0;
    for i in 0..=n {
        let (th, w, a) = poly7(0.0, PI, 0.5, i as f64 * dt);
        let p = m.inverse_dynamics(th, w, a).unwrap() * w;
        let weight = if i == 0 || i == n {
            1.0
        } else if i % 2 == 1 {
            4.0
        } else {
            2.0
        };
        work += weight * p * dt / 3.0;
    }
    let (th, w, _) = poly7(0.0, PI, 0.5, n as f64 * dt);
    let kinetic = 0.5 * m.reduced(th, w).unwrap().mass_kgm2 * w * w;
    assert!(
        (work - kinetic).abs() < 1e-9 * kinetic,
        "{work} vs {kinetic}"
    );
}

#[test]
fn angles_a_full_turn_apart_give_the_same_dynamics() {
    let m = urdf();
    for th in [0.3, 1.7, 4.4] {
        let a = m.reduced(th, 3.0).unwrap();
        for k in [-3.0, 1.0, 50.0] {
            let b = m.reduced(th + k * TAU, 3.0).unwrap();
            assert!((a.mass_kgm2 - b.mass_kgm2).abs() < 1e-12 * a.mass_kgm2);
            assert!((a.bias_nm - b.bias_nm).abs() < 1e-11 * bias_scale() * 9.0);
        }
    }
}

#[test]
fn mjcf_and_urdf_give_the_same_model() {
    let (u, x) = (urdf(), mjcf());
    assert_eq!(x.joint_count(), 3);
    assert_eq!(x.transmission_ratio(), 4.0);
    assert_eq!(x.joint_name(x.input_joint()), Some("joint1"));
    for i in 0..200 {
        let th = -7.0 + i as f64 * 0.0707;
        let a = u.reduced(th, 2.5).unwrap();
        let b = x.reduced(th, 2.5).unwrap();
        assert!((a.mass_kgm2 - b.mass_kgm2).abs() < 1e-12 * a.mass_kgm2);
        assert!((a.bias_nm - b.bias_nm).abs() < 1e-12 * bias_scale() * 6.25);
    }
    let report = against_thesis_robot(&x, &ValidateOptions::default()).unwrap();
    assert!(
        report.max_abs_difference_nm < 1e-9,
        "{}",
        report.max_abs_difference_nm
    );
}

#[test]
fn transmission_ratio_and_inertia_offset_can_be_changed() {
    let mut m = urdf();
    m.set_transmission_ratio(2.0).unwrap();
    assert_eq!(m.motor_torque_nm(1.0), 0.5);
    assert!(m.set_transmission_ratio(0.0).is_err());
    assert!(m.set_transmission_ratio(f64::NAN).is_err());
    assert_eq!(m.transmission_ratio(), 2.0);
    // The thesis's controller model error: +0.001 kg·m² on link 1 adds exactly that to M̄
    // (link 1 turns at θ̇1) and leaves F̄ unchanged.
    let base = urdf();
    let off = urdf().with_input_link_inertia_offset(1e-3).unwrap();
    for th in [0.0, 1.0, 2.5] {
        let (a, b) = (
            base.reduced(th, 4.0).unwrap(),
            off.reduced(th, 4.0).unwrap(),
        );
        assert!((b.mass_kgm2 - a.mass_kgm2 - 1e-3).abs() < 1e-15);
        assert!((b.bias_nm - a.bias_nm).abs() < 1e-15);
    }
    assert!(urdf().with_input_link_inertia_offset(-1.0).is_err());
}

#[test]
fn non_finite_states_are_errors() {
    let m = urdf();
    assert!(m.reduced(f64::NAN, 0.0).is_err());
    assert!(m.reduced(0.0, f64::INFINITY).is_err());
}

#[test]
fn joint_friction_and_armature_match_the_hand_model() {
    // Viscous 0.01 N·m·s/rad and Coulomb 0.02 N·m on joint1 as URDF <dynamics> are the hand
    // model's link-side friction.
    let text = std::fs::read_to_string(example("fourbar.urdf")).unwrap();
    let from = r#"<joint name="joint1" type="continuous">"#;
    let text = text.replacen(
        from,
        &format!(r#"{from}<dynamics damping="0.01" friction="0.02"/>"#),
        1,
    );
    let m = prototype::load_str(&text, "friction.urdf").unwrap();
    let mut params = fourbar_core::RobotParams::THESIS;
    params.viscous_nms_per_rad = 0.01;
    params.coulomb_nm = 0.02;
    let hand_model = FourBarModel::new(params).unwrap();
    for (th, w) in [(0.4, 3.0), (2.0, -5.0), (1.0, 0.0)] {
        let (a, b) = (
            m.reduced(th, w).unwrap(),
            hand_model.reduced(th, w).unwrap(),
        );
        assert!((a.friction_nm - b.friction_nm).abs() < 1e-15, "{a:?} {b:?}");
    }
    // Damping on the rocker joint acts through its velocity ratio: c · (dθ3/dθ1)² · θ̇1.
    let from = r#"<joint name="joint3" type="continuous">"#;
    let text = std::fs::read_to_string(example("fourbar.urdf"))
        .unwrap()
        .replacen(from, &format!(r#"{from}<dynamics damping="0.03"/>"#), 1);
    let m = prototype::load_str(&text, "rocker.urdf").unwrap();
    for th in [0.3, 1.9, 4.2] {
        let f = m.reduced(th, 2.0).unwrap().friction_nm;
        let w3 = hand(th).w3;
        assert!((f - 0.03 * w3 * w3 * 2.0).abs() < 1e-15);
    }
    // MJCF armature on joint1 is the rotor inertia reflected to the link side: the hand
    // model's rotor_inertia_kgm2 · ratio².
    let text = std::fs::read_to_string(example("fourbar.xml"))
        .unwrap()
        .replacen(
            r#"<joint name="joint1" type="hinge" pos="0 0 0" axis="0 0 1"/>"#,
            r#"<joint name="joint1" type="hinge" pos="0 0 0" axis="0 0 1" armature="1.6e-4"/>"#,
            1,
        );
    let m = prototype::load_str(&text, "armature.xml").unwrap();
    let mut params = fourbar_core::RobotParams::THESIS;
    params.rotor_inertia_kgm2 = 1e-5;
    let hand_model = FourBarModel::new(params).unwrap();
    for th in [0.0, 1.2, 3.3] {
        let (a, b) = (
            m.reduced(th, 4.0).unwrap(),
            hand_model.reduced(th, 4.0).unwrap(),
        );
        assert!((a.mass_kgm2 - b.mass_kgm2).abs() < 1e-12 * b.mass_kgm2);
        assert!((a.bias_nm - b.bias_nm).abs() < 1e-15);
    }
}

#[test]
fn plant_effects_on_the_input_joint_match_the_hand_model() {
    let m = urdf()
        .with_input_joint_terms(0.004, 0.01, 3e-5 * 16.0)
        .unwrap();
    let mut params = fourbar_core::RobotParams::THESIS;
    params.viscous_nms_per_rad = 0.004;
    params.coulomb_nm = 0.01;
    params.rotor_inertia_kgm2 = 3e-5; // motor side, x 4² on the link side
    let hand_model = FourBarModel::new(params).unwrap();
    for (th, w, a) in [(0.2, 3.0, 10.0), (2.2, -6.0, -40.0), (5.0, 0.0, 1.0)] {
        let x = m.inverse_dynamics(th, w, a).unwrap();
        let y = hand_model.inverse_dynamics(th, w, a).unwrap();
        assert!((x - y).abs() < 1e-15, "{x} {y}");
    }
    assert!(urdf().with_input_joint_terms(-1.0, 0.0, 0.0).is_err());
}

#[test]
fn the_model_can_be_shared_between_threads() {
    fn shareable<T: Send + Sync + Clone + 'static>(_: &T) {}
    let m = urdf();
    shareable(&m);
    let copy = m.clone();
    let t = std::thread::spawn(move || copy.reduced(1.0, 2.0).unwrap());
    assert_eq!(t.join().unwrap(), m.reduced(1.0, 2.0).unwrap());
}

#[test]
fn link_angles_are_the_thesis_angles() {
    let m = urdf();
    let (j1, j2, j3) = (
        m.joint_index("joint1").unwrap(),
        m.joint_index("joint2").unwrap(),
        m.joint_index("joint3").unwrap(),
    );
    for i in 0..50 {
        let th = -4.0 + i as f64 * 0.173;
        let ev = m.evaluate(th, 0.0).unwrap();
        let h = hand(th);
        assert!(wrap(m.link_angle_rad(&ev, j1).unwrap() - th).abs() < 1e-14);
        assert!(wrap(m.link_angle_rad(&ev, j2).unwrap() - h.phi2).abs() < 1e-13);
        assert!(wrap(m.link_angle_rad(&ev, j3).unwrap() - h.theta3).abs() < 1e-13);
    }
    let ev = m.evaluate(0.0, 0.0).unwrap();
    assert_eq!(m.link_angle_rad(&ev, 3), None);
}

#[test]
fn a_link_split_into_welded_parts_is_one_rigid_body() {
    // Link 2 as two halves welded by a fixed joint (turned 90°): m2/2 each, centres of mass
    // a = 30 mm either side of Lc2, each Izz = I2/2 − (m2/2)a², so that the parallel-axis
    // theorem gives back m2, Lc2 and I2 exactly.
    let a = 0.03;
    let half_izz = I2 / 2.0 - M2 / 2.0 * a * a;
    let text = std::fs::read_to_string(example("fourbar.urdf")).unwrap();
    let start = text.find(r#"<link name="link2">"#).unwrap();
    let end = start + text[start..].find("</link>").unwrap() + "</link>".len();
    let split = format!(
        r#"<link name="link2">
    <inertial>
      <origin xyz="{c1} 0 0"/>
      <mass value="{m}"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1.5e-4" iyz="0" izz="{half_izz}"/>
    </inertial>
  </link>
  <link name="link2_outer">
    <inertial>
      <origin xyz="0 -{c2} 0"/>
      <mass value="{m}"/>
      <inertia ixx="1.5e-4" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="{half_izz}"/>
    </inertial>
  </link>
  <joint name="link2_weld" type="fixed">
    <parent link="link2"/>
    <child link="link2_outer"/>
    <origin xyz="0.06 0 0" rpy="0 0 1.5707963267948966"/>
  </joint>"#,
        c1 = LC2 - a,
        c2 = LC2 + a - 0.06,
        m = M2 / 2.0,
    );
    let text = format!("{}{}{}", &text[..start], split, &text[end..]);
    let m = prototype::load_str(&text, "split.urdf").unwrap();
    assert_eq!(m.joint_count(), 3);
    let j2 = m.joint_index("joint2").unwrap();
    assert!((m.body_mass_kg(j2).unwrap() - M2).abs() < 1e-15);
    assert!((m.body_inertia_kgm2(j2).unwrap() - I2).abs() < 1e-15);
    let whole = urdf();
    for i in 0..40 {
        let th = i as f64 * 0.161;
        let (x, y) = (m.reduced(th, 3.0).unwrap(), whole.reduced(th, 3.0).unwrap());
        assert!((x.mass_kgm2 - y.mass_kgm2).abs() < 1e-12 * y.mass_kgm2);
        assert!((x.bias_nm - y.bias_nm).abs() < 1e-12 * 9.0 * bias_scale());
    }
}

#[test]
fn random_crank_rockers_match_the_closed_form() {
    // Random Grashof crank-rockers (shortest link the crank, s + longest ≤ sum of the other two
    // with a margin so that the transmission angle stays away from 0): the importer is not
    // tuned to Table 2.1.
    let mut rng = Rng(0xdead_beef_cafe_f00d);
    let mut built = 0;
    while built < 12 {
        let p = Bar4 {
            d1: rng.uniform(0.02, 0.08),
            d2: rng.uniform(0.08, 0.25),
            d3: rng.uniform(0.08, 0.25),
            l: rng.uniform(0.08, 0.25),
            lc1: rng.uniform(-0.02, 0.05),
            lc2: rng.uniform(0.0, 0.2),
            lc3: rng.uniform(0.0, 0.2),
            m1: rng.uniform(0.01, 1.0),
            m2: rng.uniform(0.01, 1.0),
            m3: rng.uniform(0.01, 1.0),
            i1: rng.uniform(1e-6, 1e-3),
            i2: rng.uniform(1e-6, 1e-3),
            i3: rng.uniform(1e-6, 1e-3),
        };
        let others = [p.d2, p.d3, p.l];
        let longest = others.iter().copied().fold(0.0, f64::max);
        let sum: f64 = others.iter().sum();
        if p.d1 >= others.iter().copied().fold(1.0, f64::min)
            || p.d1 + longest > (sum - longest) - 0.03
        {
            continue;
        }
        built += 1;
        let m = prototype::load_str(&urdf_of(&p), "random.urdf").unwrap();
        let scale = (0..360)
            .map(|i| hand_of(&p, i as f64 * TAU / 360.0).bias_per_rate2.abs())
            .fold(0.0, f64::max);
        for i in 0..60 {
            let th = rng.uniform(-7.0, 7.0);
            let h = hand_of(&p, th);
            let r = m.reduced(th, 1.0).unwrap();
            assert!((r.mass_kgm2 - h.mass).abs() < 1e-12 * h.mass, "{p:?} {i}");
            assert!(
                (r.bias_nm - h.bias_per_rate2).abs() < 1e-12 * scale,
                "{p:?} {i}"
            );
        }
    }
}
