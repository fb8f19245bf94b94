//! Shared by the integration tests: an independent closed-form model of the thesis four-bar
//! in absolute link angles (circle intersection for C, Cramer's rule for velocities and
//! accelerations), written from docs/model.md's conventions without using the crate's code.
#![allow(dead_code, missing_docs)]

/// Table 2.1 in SI (docs/model.md).
pub const D1: f64 = 0.06858;
pub const D2: f64 = 0.149225;
pub const D3: f64 = 0.1143;
pub const L: f64 = 0.149225;
pub const LC1: f64 = 0.029748;
pub const LC2: f64 = 0.0746125;
pub const LC3: f64 = 0.05354;
pub const M1: f64 = 0.088;
pub const M2: f64 = 0.166;
pub const M3: f64 = 0.138;
pub const I1: f64 = 6.449e-5;
pub const I2: f64 = 4.63e-4;
pub const I3: f64 = 2.265e-4;

/// Path of a file in the workspace's examples/ directory.
pub fn example(name: &str) -> String {
    format!("{}/../../examples/{name}", env!("CARGO_MANIFEST_DIR"))
}

fn e(a: f64) -> [f64; 2] {
    [a.cos(), a.sin()]
}
fn jp(v: [f64; 2]) -> [f64; 2] {
    [-v[1], v[0]]
}
fn add(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] + b[0], a[1] + b[1]]
}
fn sc(k: f64, a: [f64; 2]) -> [f64; 2] {
    [k * a[0], k * a[1]]
}
fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// Solves [c1 c2] x = r by Cramer's rule.
fn cramer(c1: [f64; 2], c2: [f64; 2], r: [f64; 2]) -> (f64, f64) {
    let det = c1[0] * c2[1] - c1[1] * c2[0];
    (
        (r[0] * c2[1] - r[1] * c2[0]) / det,
        (c1[0] * r[1] - c1[1] * r[0]) / det,
    )
}

/// Geometry and mass properties of a four-bar in docs/model.md's convention.
#[derive(Debug, Clone, Copy)]
pub struct Bar4 {
    pub d1: f64,
    pub d2: f64,
    pub d3: f64,
    pub l: f64,
    pub lc1: f64,
    pub lc2: f64,
    pub lc3: f64,
    pub m1: f64,
    pub m2: f64,
    pub m3: f64,
    pub i1: f64,
    pub i2: f64,
    pub i3: f64,
}

/// Table 2.1.
pub const THESIS: Bar4 = Bar4 {
    d1: D1,
    d2: D2,
    d3: D3,
    l: L,
    lc1: LC1,
    lc2: LC2,
    lc3: LC3,
    m1: M1,
    m2: M2,
    m3: M3,
    i1: I1,
    i2: I2,
    i3: I3,
};

/// Closed-form state of a four-bar ("up" branch) at θ1.
#[derive(Debug, Clone, Copy)]
pub struct Hand {
    /// Absolute angle of link 2, rad.
    pub phi2: f64,
    /// Absolute angle of link 3, rad.
    pub theta3: f64,
    /// dφ2/dθ1, dθ3/dθ1.
    pub w2: f64,
    pub w3: f64,
    /// Reduced inertia, kg·m².
    pub mass: f64,
    /// F̄ per unit θ̇1², N·m·s².
    pub bias_per_rate2: f64,
}

/// The thesis robot at θ1.
pub fn hand(theta1: f64) -> Hand {
    hand_of(&THESIS, theta1)
}

/// Four-bar `p` at θ1.
pub fn hand_of(p4: &Bar4, theta1: f64) -> Hand {
    let Bar4 {
        d1,
        d2,
        d3,
        l,
        lc1,
        lc2,
        lc3,
        m1,
        m2,
        m3,
        i1,
        i2,
        i3,
    } = *p4;
    let b = sc(d1, e(theta1));
    let p = [-l, 0.0];
    let bp = [p[0] - b[0], p[1] - b[1]];
    let dist = dot(bp, bp).sqrt();
    let ex = sc(1.0 / dist, bp);
    let a = (d2 * d2 - d3 * d3 + dist * dist) / (2.0 * dist);
    let h = (d2 * d2 - a * a).sqrt();
    // Up branch: the triangle B, C, P keeps the orientation it has at θ1 = 0 with C above the
    // ground line, i.e. C on the clockwise side of B→P.
    let c = add(add(b, sc(a, ex)), sc(-h, jp(ex)));
    let phi2 = (c[1] - b[1]).atan2(c[0] - b[0]);
    let theta3 = (c[1] - p[1]).atan2(c[0] - p[0]);
    let (e1, e2, e3) = (e(theta1), e(phi2), e(theta3));
    // Velocity loop: d1 J e1 + d2 w2 J e2 = d3 w3 J e3 (θ̇1 = 1).
    let (w2, w3) = cramer(sc(d2, jp(e2)), sc(-d3, jp(e3)), sc(-d1, jp(e1)));
    // Acceleration loop with θ̈1 = 0.
    let r = add(add(sc(d1, e1), sc(d2 * w2 * w2, e2)), sc(-d3 * w3 * w3, e3));
    let (a2, a3) = cramer(sc(d2, jp(e2)), sc(-d3, jp(e3)), r);
    let v1 = sc(lc1, jp(e1));
    let v2 = add(sc(d1, jp(e1)), sc(lc2 * w2, jp(e2)));
    let v3 = sc(lc3 * w3, jp(e3));
    let acc1 = sc(-lc1, e1);
    let acc2 = add(
        add(sc(-d1, e1), sc(lc2 * a2, jp(e2))),
        sc(-lc2 * w2 * w2, e2),
    );
    let acc3 = add(sc(lc3 * a3, jp(e3)), sc(-lc3 * w3 * w3, e3));
    let mass =
        m1 * dot(v1, v1) + i1 + m2 * dot(v2, v2) + i2 * w2 * w2 + m3 * dot(v3, v3) + i3 * w3 * w3;
    let bias =
        m1 * dot(v1, acc1) + m2 * dot(v2, acc2) + i2 * w2 * a2 + m3 * dot(v3, acc3) + i3 * w3 * a3;
    Hand {
        phi2,
        theta3,
        w2,
        w3,
        mass,
        bias_per_rate2: bias,
    }
}

/// A URDF of four-bar `p` in the layout of examples/fourbar.urdf (ground, links 1–3, pin C
/// as a loop closure), assembled at θ1 = 0 on the up branch by the closed form.
pub fn urdf_of(p: &Bar4) -> String {
    let h = hand_of(p, 0.0);
    let inertial = |lc: f64, m: f64, i: f64| {
        format!(
            r#"<inertial><origin xyz="{lc} 0 0"/><mass value="{m}"/><inertia ixx="{}" ixy="0" ixz="0" iyy="{}" iyz="0" izz="{i}"/></inertial>"#,
            0.1 * i,
            0.95 * i
        )
    };
    format!(
        r#"<robot name="random">
  <link name="ground"/>
  <link name="link1">{i1}</link>
  <link name="link2">{i2}</link>
  <link name="link3">{i3}</link>
  <joint name="joint1" type="continuous"><parent link="ground"/><child link="link1"/><axis xyz="0 0 1"/></joint>
  <joint name="joint2" type="continuous"><parent link="link1"/><child link="link2"/><origin xyz="{d1} 0 0" rpy="0 0 {phi2}"/><axis xyz="0 0 1"/></joint>
  <joint name="joint3" type="continuous"><parent link="ground"/><child link="link3"/><origin xyz="-{l} 0 0" rpy="0 0 {th3}"/><axis xyz="0 0 1"/></joint>
  <loop_closure name="c"><parent link="link2"/><child link="link3"/><parent_origin xyz="{d2} 0 0"/><child_origin xyz="{d3} 0 0"/></loop_closure>
</robot>"#,
        i1 = inertial(p.lc1, p.m1, p.i1),
        i2 = inertial(p.lc2, p.m2, p.i2),
        i3 = inertial(p.lc3, p.m3, p.i3),
        d1 = p.d1,
        d2 = p.d2,
        d3 = p.d3,
        l = p.l,
        phi2 = h.phi2,
        th3 = h.theta3,
    )
}

/// docs/model.md's corrected eq 2.72: θ0 + (θf − θ0)(35s⁴ − 84s⁵ + 70s⁶ − 20s⁷), s = t/tf, with
/// its first two derivatives.
pub fn poly7(theta0: f64, thetaf: f64, tf: f64, t: f64) -> (f64, f64, f64) {
    let s = (t / tf).clamp(0.0, 1.0);
    let d = thetaf - theta0;
    let p = 35.0 * s.powi(4) - 84.0 * s.powi(5) + 70.0 * s.powi(6) - 20.0 * s.powi(7);
    let dp = 140.0 * s.powi(3) - 420.0 * s.powi(4) + 420.0 * s.powi(5) - 140.0 * s.powi(6);
    let ddp = 420.0 * s.powi(2) - 1680.0 * s.powi(3) + 2100.0 * s.powi(4) - 840.0 * s.powi(5);
    (theta0 + d * p, d * dp / tf, d * ddp / (tf * tf))
}

/// The thesis 3-s cycle (5.1.1): dwell 0.5 s at 0, move to π in 0.5 s, dwell 1 s, move back
/// in 0.5 s, dwell 0.5 s.
pub fn thesis_cycle(t: f64) -> (f64, f64, f64) {
    use std::f64::consts::PI;
    match t {
        t if t < 0.5 => (0.0, 0.0, 0.0),
        t if t < 1.0 => poly7(0.0, PI, 0.5, t - 0.5),
        t if t < 2.0 => (PI, 0.0, 0.0),
        t if t < 2.5 => poly7(PI, 0.0, 0.5, t - 2.0),
        _ => (0.0, 0.0, 0.0),
    }
}
