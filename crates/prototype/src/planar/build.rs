//! Building a [`PlanarModel`] from a [`Description`]: welding fixed joints, ordering the
//! movable joints as a tree, choosing the input and the plane, merging mass properties,
//! projecting the loop closures, then assembling the chain and tabulating it over the input
//! range (the module doc of [`super`] gives the formulation).

use std::f64::consts::TAU;

use nalgebra::Vector3;

use super::{
    AXIS_TOL, Body, Closure, Dep, GROUND, InputRange, Jac, MAX_DEP, MAX_JOINTS, MAX_LOOPS,
    PlanarModel, Q, SUBSTEPS, TABLE_NODES, V2,
};
use crate::description::{Description, JointKind};
use crate::error::{ErrorKind, ImportError};

impl PlanarModel {
    /// Builds the model: merges fixed joints, checks planarity, mobility and mass properties,
    /// assembles the chain at the file's configuration and follows it over the input range.
    ///
    /// # Errors
    /// Every reason a file cannot give a planar one-DOF model, located at the element
    /// concerned (see [`ErrorKind`]).
    pub fn from_description(desc: &Description) -> Result<Self, ImportError> {
        let groups = weld_fixed_joints(desc);
        let tree = JointTree::new(desc, &groups)?;
        let (input_desc, input) = input_joint(desc, &groups, &tree)?;
        let plane = Plane::new(desc, input_desc, &tree.order)?;
        let (bodies, names, body_names) = merged_bodies(desc, &groups, &tree, &plane)?;
        let closures = projected_closures(desc, &groups, &tree, &plane)?;
        let n = tree.order.len();
        let n_loops = desc.closures.len();
        let scale = length_scale(&bodies[..n], &closures[..n_loops]);

        let mut dep = [0usize; MAX_DEP];
        for (slot, b) in dep.iter_mut().zip((0..n).filter(|&b| b != input)) {
            *slot = b;
        }
        let range = match (desc.joints[input_desc].limits, bodies[input].prismatic) {
            (Some((lower, upper)), _) => InputRange::Limited { lower, upper },
            (None, false) => InputRange::FullTurn,
            (None, true) => {
                return Err(
                    desc.joint_error(input_desc, ErrorKind::MissingElement { name: "limit" })
                );
            }
        };
        let mut model = Self {
            n,
            bodies,
            n_loops,
            closures,
            input,
            n_dep: n - 1,
            dep,
            names,
            body_names,
            range,
            table_lo: 0.0,
            table_h: 1.0,
            table_q: Vec::new(),
            table_s: Vec::new(),
            reference: [0.0; MAX_JOINTS],
            // Newton switches to its final polishing step below this residual (quadratic
            // convergence then leaves round-off only).
            tol_m: 1e-8 * scale,
            ratio: desc.transmission_ratio,
            normal: plane.normal,
            min_conditioning: f64::INFINITY,
            coulomb_smoothing_rad_s: 0.0,
        };
        model.build_table(desc, input_desc)?;
        Ok(model)
    }

    /// Assembles at the file's configuration and follows the chain over the input range.
    fn build_table(&mut self, desc: &Description, input_desc: usize) -> Result<(), ImportError> {
        let closure_err = |input: f64, residual_m: f64| {
            self.step_error(desc, input_desc, StepFail::Closure { input, residual_m })
        };
        // Assembly from the file's configuration, with the step limited so that a file whose
        // loop is not closed exactly is pulled onto the nearest assembly, not thrown across.
        let mut q: Q = [0.0; MAX_JOINTS];
        let solved = self
            .solve(&mut q, 60, 0.2)
            .map_err(|r| closure_err(0.0, r))?;
        self.reference = q;
        let mut jac = solved.jac;
        let mut cond = self.cond_of(&jac);
        if cond.abs() < 1e-9 {
            return Err(desc.joint_error(input_desc, ErrorKind::ParallelSingularity { input: 0.0 }));
        }
        self.min_conditioning = cond.abs();
        let (lo, hi) = match self.range {
            InputRange::FullTurn => (0.0, TAU),
            InputRange::Limited { lower, upper } => (lower, upper),
        };
        let steps = TABLE_NODES * SUBSTEPS;
        let h = (hi - lo) / steps as f64;
        // Walk from the file's configuration (input 0) to the range start, then over the range.
        let mut u = 0.0;
        let walk_steps = ((lo - u).abs() / h).ceil().max(1.0) as usize;
        let dh = (lo - u) / walk_steps as f64;
        if dh != 0.0 {
            for _ in 0..walk_steps {
                self.continue_step(&mut q, &mut u, dh, &mut jac, &mut cond)
                    .map_err(|e| self.step_error(desc, input_desc, e))?;
            }
        }
        let mut table_q = Vec::with_capacity(TABLE_NODES + 1);
        let mut table_s = Vec::with_capacity(TABLE_NODES + 1);
        let start = q;
        for node in 0..=TABLE_NODES {
            let (qd, s) = self.node_values(&q)?;
            table_q.push(qd);
            table_s.push(s);
            if node == TABLE_NODES {
                break;
            }
            for sub in 0..SUBSTEPS {
                // Land exactly on the node coordinate to keep the table grid exact.
                let target = lo + h * (node * SUBSTEPS + sub + 1) as f64;
                let du = target - u;
                self.continue_step(&mut q, &mut u, du, &mut jac, &mut cond)
                    .map_err(|e| self.step_error(desc, input_desc, e))?;
            }
        }
        if self.range == InputRange::FullTurn {
            let mut mismatch: f64 = 0.0;
            for &d in &self.dep[..self.n_dep] {
                let diff = q[d] - start[d];
                let m = if self.bodies[d].prismatic {
                    diff.abs()
                } else {
                    (diff - TAU * (diff / TAU).round()).abs()
                };
                mismatch = mismatch.max(m);
            }
            if mismatch > 1e-6 {
                return Err(desc.joint_error(input_desc, ErrorKind::NotPeriodic { mismatch }));
            }
        }
        self.table_lo = lo;
        self.table_h = (hi - lo) / TABLE_NODES as f64;
        self.table_q = table_q;
        self.table_s = table_s;
        Ok(())
    }

    fn step_error(&self, desc: &Description, input_desc: usize, e: StepFail) -> ImportError {
        match e {
            StepFail::Closure { input, residual_m } => {
                let kind = ErrorKind::LoopCannotClose { input, residual_m };
                if desc.closures.is_empty() {
                    desc.joint_error(input_desc, kind)
                } else {
                    desc.closure_error(0, kind)
                }
            }
            StepFail::Singular { input } => {
                desc.joint_error(input_desc, ErrorKind::ParallelSingularity { input })
            }
        }
    }

    /// Dependent coordinates and slopes at an assembled `q` (for the table).
    fn node_values(&self, q: &Q) -> Result<(Dep, Dep), ImportError> {
        let fr = self.frames(q);
        let (_, jac) = self.closure(&fr);
        let s = self.slopes(&jac).unwrap_or([0.0; MAX_JOINTS]);
        let mut qd = Dep::zeros();
        let mut sd = Dep::zeros();
        for i in 0..self.n_dep {
            qd[i] = q[self.dep[i]];
            sd[i] = s[self.dep[i]];
        }
        Ok((qd, sd))
    }

    /// One predictor–corrector continuation step of the input by `du`.
    /// `jac` is the closure Jacobian at `q` on entry and at the new `q` on return.
    fn continue_step(
        &mut self,
        q: &mut Q,
        u: &mut f64,
        du: f64,
        jac: &mut Jac,
        cond: &mut f64,
    ) -> Result<(), StepFail> {
        let s = self.slopes(jac).ok_or(StepFail::Singular { input: *u })?;
        let mut pred = *q;
        for b in 0..self.n {
            pred[b] += s[b] * du;
        }
        let mut next = pred;
        let solved = self
            .solve(&mut next, 20, f64::INFINITY)
            .map_err(|residual_m| StepFail::Closure {
                input: *u + du,
                residual_m,
            })?;
        // A large corrector move means the predictor was far from any nearby solution: the
        // branch ends (dead point) or another branch was reached.
        let moved = (0..self.n)
            .map(|b| (next[b] - pred[b]).abs())
            .fold(0.0, f64::max);
        if moved > 0.05 {
            return Err(StepFail::Closure {
                input: *u + du,
                residual_m: solved.residual_m,
            });
        }
        let c = self.cond_of(&solved.jac);
        if c.abs() < 1e-9 || c.signum() != cond.signum() {
            return Err(StepFail::Singular { input: *u + du });
        }
        self.min_conditioning = self.min_conditioning.min(c.abs());
        *cond = c;
        *jac = solved.jac;
        *q = next;
        *u += du;
        Ok(())
    }
}

/// The welded groups of links: `of_link[l]` is the representative of link `l`'s group, and
/// `ground` that of link 0's.
struct Groups {
    of_link: Vec<usize>,
    ground: usize,
}

/// Fixed joints weld links into groups (union–find, ground = group of link 0).
fn weld_fixed_joints(desc: &Description) -> Groups {
    let nl = desc.links.len();
    let mut group: Vec<usize> = (0..nl).collect();
    fn find(g: &mut [usize], mut i: usize) -> usize {
        while g[i] != i {
            g[i] = g[g[i]];
            i = g[i];
        }
        i
    }
    for j in desc.joints.iter().filter(|j| j.kind == JointKind::Fixed) {
        let (a, b) = (find(&mut group, j.parent), find(&mut group, j.child));
        if a != b {
            // Keep the ground's representative as the ground's.
            let (keep, drop) = if a == find(&mut group, 0) {
                (a, b)
            } else {
                (b, a)
            };
            group[drop] = keep;
        }
    }
    let of_link: Vec<usize> = (0..nl).map(|i| find(&mut group, i)).collect();
    let ground = of_link.first().copied().unwrap_or(0);
    Groups { of_link, ground }
}

/// The movable joints as a tree from the ground, breadth first: body k is the child group of
/// joint `order[k]`.
struct JointTree {
    /// Description indices of the movable joints, in file order.
    movable: Vec<usize>,
    /// Description indices of the movable joints, parents before children.
    order: Vec<usize>,
    /// Body index of each link group (GROUND for the ground and unused entries).
    body_of_group: Vec<usize>,
}

impl JointTree {
    /// Orders the movable joints, checking the sizes, the mobility (one degree of freedom)
    /// and that they form one tree rooted at the ground.
    fn new(desc: &Description, groups: &Groups) -> Result<Self, ImportError> {
        let gr = &groups.of_link;
        let movable: Vec<usize> = (0..desc.joints.len())
            .filter(|&k| desc.joints[k].kind != JointKind::Fixed)
            .collect();
        if movable.len() > MAX_JOINTS {
            return Err(desc.file_error(ErrorKind::TooLarge {
                what: "movable joints",
                found: movable.len(),
                max: MAX_JOINTS,
            }));
        }
        if desc.closures.len() > MAX_LOOPS {
            return Err(desc.closure_error(
                MAX_LOOPS,
                ErrorKind::TooLarge {
                    what: "loop closures",
                    found: desc.closures.len(),
                    max: MAX_LOOPS,
                },
            ));
        }
        let dof = movable.len() as i64 - 2 * desc.closures.len() as i64;
        if dof != 1 {
            return Err(desc.file_error(ErrorKind::UnsupportedDof { dof }));
        }
        let mut order: Vec<usize> = Vec::with_capacity(movable.len());
        let mut body_of_group: Vec<usize> = vec![GROUND; desc.links.len()];
        let mut frontier = vec![groups.ground];
        while let Some(g) = frontier.pop() {
            for &k in &movable {
                let j = &desc.joints[k];
                if gr[j.parent] == g && !order.contains(&k) {
                    let child = gr[j.child];
                    if child == groups.ground || body_of_group[child] != GROUND {
                        return Err(desc.joint_error(
                            k,
                            ErrorKind::BadTree {
                                reason: "this joint joins two links already welded or \
                                         connected; close loops with a loop closure"
                                    .to_owned(),
                            },
                        ));
                    }
                    body_of_group[child] = order.len();
                    order.push(k);
                    frontier.insert(0, child);
                }
            }
        }
        if let Some(lost) = movable.iter().copied().find(|k| !order.contains(k)) {
            return Err(desc.joint_error(
                lost,
                ErrorKind::BadTree {
                    reason: "this joint is not connected to the ground".to_owned(),
                },
            ));
        }
        Ok(Self {
            movable,
            order,
            body_of_group,
        })
    }

    /// The body carried by the group of link `link` (GROUND for the ground).
    fn body_of_link(&self, groups: &Groups, link: usize) -> usize {
        self.body_of_group[groups.of_link[link]]
    }
}

/// The input joint: the actuated one, else the first movable joint on the ground; returns
/// its description index and its body index.
fn input_joint(
    desc: &Description,
    groups: &Groups,
    tree: &JointTree,
) -> Result<(usize, usize), ImportError> {
    let input_desc = match desc.input_joint {
        Some(k) => k,
        None => tree
            .movable
            .iter()
            .copied()
            .find(|&k| groups.of_link[desc.joints[k].parent] == groups.ground)
            .unwrap_or(tree.order[0]),
    };
    let input = tree
        .order
        .iter()
        .position(|&k| k == input_desc)
        .ok_or_else(|| {
            desc.joint_error(
                input_desc,
                ErrorKind::BadValue {
                    attribute: "joint",
                    value: desc.joints[input_desc].name.clone(),
                    expected: "a movable joint as the actuated joint",
                },
            )
        })?;
    Ok((input_desc, input))
}

/// The plane of motion: unit normal and an orthonormal basis (e1, e2) of the plane.
struct Plane {
    normal: Vector3<f64>,
    e1: Vector3<f64>,
    e2: Vector3<f64>,
}

impl Plane {
    /// Normal along the input's axis if revolute, else the first revolute axis; refuses
    /// gravity with a component in the plane (the model has no potential term).
    fn new(desc: &Description, input_desc: usize, order: &[usize]) -> Result<Self, ImportError> {
        let normal = if desc.joints[input_desc].kind == JointKind::Revolute {
            desc.joints[input_desc].axis
        } else {
            order
                .iter()
                .map(|&k| &desc.joints[k])
                .find(|j| j.kind == JointKind::Revolute)
                .map(|j| j.axis)
                .ok_or_else(|| desc.file_error(ErrorKind::NoPlane))?
        };
        let normal = normal.normalize();
        let e1 = {
            let x = Vector3::x();
            let cand = if normal.cross(&x).norm() > 0.5 {
                x
            } else {
                Vector3::y()
            };
            (cand - normal * normal.dot(&cand)).normalize()
        };
        let e2 = normal.cross(&e1);
        // The model interface has no potential term: gravity must be along the joint axes
        // (the thesis robot moves in the horizontal plane) or absent.
        let g = desc.gravity_m_s2;
        if g.cross(&normal).norm() > 1e-9 * g.norm().max(1.0) {
            return Err(desc.file_error(ErrorKind::Unsupported {
                what: format!(
                    "gravity ({}, {}, {}) m/s² has a component in the plane of motion (normal \
                     ({}, {}, {})); the model has no potential term, so the joint axes must be \
                     vertical (URDF: gravity is -z) or gravity zero (MJCF <option gravity>)",
                    g.x, g.y, g.z, normal.x, normal.y, normal.z
                ),
            }));
        }
        Ok(Self { normal, e1, e2 })
    }

    /// A point or direction in plane coordinates.
    fn project(&self, p: &Vector3<f64>) -> V2 {
        V2::new(p.dot(&self.e1), p.dot(&self.e2))
    }
}

/// The bodies, the names of their joints and the names of the bodies (their child links).
type MergedBodies = ([Body; MAX_JOINTS], Vec<String>, Vec<String>);

/// The bodies: joint data and the mass properties of each welded group merged by the
/// parallel-axis theorem; with the joint names and the bodies' (child links') names.
fn merged_bodies(
    desc: &Description,
    groups: &Groups,
    tree: &JointTree,
    plane: &Plane,
) -> Result<MergedBodies, ImportError> {
    let gr = &groups.of_link;
    let normal = plane.normal;
    let mut bodies = [Body::default(); MAX_JOINTS];
    let mut names = Vec::with_capacity(tree.order.len());
    let mut body_names = Vec::with_capacity(tree.order.len());
    for (b, &k) in tree.order.iter().enumerate() {
        let j = &desc.joints[k];
        let along = j.axis.dot(&normal);
        let off_plane = match j.kind {
            JointKind::Revolute => j.axis.cross(&normal).norm(),
            _ => along.abs(),
        };
        if off_plane > AXIS_TOL {
            return Err(desc.joint_error(
                k,
                ErrorKind::NotPlanar {
                    axis: j.axis.into(),
                    normal: normal.into(),
                },
            ));
        }
        // GROUND when the parent is the ground group.
        let parent = tree.body_of_link(groups, j.parent);
        let g = gr[j.child];
        let members: Vec<usize> = (0..desc.links.len()).filter(|&l| gr[l] == g).collect();
        let mut mass = 0.0;
        let mut first = Vector3::zeros();
        for &l in &members {
            if let Some(i) = &desc.links[l].inertial {
                mass += i.mass_kg;
                first += i.com_m * i.mass_kg;
            }
        }
        if mass <= 0.0 {
            return Err(desc.link_error(
                j.child,
                ErrorKind::MissingInertial {
                    link: desc.links[j.child].name.clone(),
                },
            ));
        }
        let com = first / mass;
        let mut inertia_n = 0.0;
        for &l in &members {
            if let Some(i) = &desc.links[l].inertial {
                let r = i.com_m - com;
                let r_perp = r - normal * r.dot(&normal);
                inertia_n +=
                    normal.dot(&(i.inertia_kgm2 * normal)) + i.mass_kg * r_perp.norm_squared();
            }
        }
        let axis0 = match j.kind {
            JointKind::Prismatic => plane.project(&j.axis).normalize(),
            _ => plane.project(&j.origin_m),
        };
        let ancestors = match parent {
            GROUND => 0,
            p => bodies[p].ancestors,
        } | (1 << b);
        bodies[b] = Body {
            prismatic: j.kind == JointKind::Prismatic,
            sign: if along >= 0.0 { 1.0 } else { -1.0 },
            parent,
            axis0,
            ancestors,
            mass_kg: mass,
            angle0_rad: {
                let x = plane.project(&desc.links[j.child].frame_x);
                x.y.atan2(x.x)
            },
            com0_m: plane.project(&com),
            inertia_kgm2: inertia_n,
            damping: j.damping,
            friction: j.friction,
            armature: j.armature,
        };
        names.push(j.name.clone());
        body_names.push(desc.links[j.child].name.clone());
    }
    Ok((bodies, names, body_names))
}

/// The loop closures, projected: a pin's two points need only coincide in the plane.
fn projected_closures(
    desc: &Description,
    groups: &Groups,
    tree: &JointTree,
    plane: &Plane,
) -> Result<[Closure; MAX_LOOPS], ImportError> {
    let mut closures = [Closure::default(); MAX_LOOPS];
    for (c, (slot, cd)) in closures.iter_mut().zip(&desc.closures).enumerate() {
        let b1 = tree.body_of_link(groups, cd.link1);
        let b2 = tree.body_of_link(groups, cd.link2);
        if b1 == b2 {
            return Err(desc.closure_error(
                c,
                ErrorKind::BadTree {
                    reason: "the loop closure joins a rigid body to itself".to_owned(),
                },
            ));
        }
        *slot = Closure {
            body1: b1,
            p1: plane.project(&cd.point1_m),
            body2: b2,
            p2: plane.project(&cd.point2_m),
        };
    }
    Ok(closures)
}

/// Length scale for the Newton tolerance: the extent of the revolute joints' points and the
/// closure points (at least 1 mm).
fn length_scale(bodies: &[Body], closures: &[Closure]) -> f64 {
    let mut lo = V2::repeat(f64::INFINITY);
    let mut hi = V2::repeat(f64::NEG_INFINITY);
    let points = bodies
        .iter()
        .filter(|b| !b.prismatic)
        .map(|b| b.axis0)
        .chain(closures.iter().flat_map(|c| [c.p1, c.p2]));
    for p in points {
        lo = lo.inf(&p);
        hi = hi.sup(&p);
    }
    let extent = (hi - lo).norm();
    if extent.is_finite() && extent > 1e-3 {
        extent
    } else {
        1e-3
    }
}

/// Why one continuation step failed.
#[derive(Clone, Copy, Debug)]
enum StepFail {
    Closure { input: f64, residual_m: f64 },
    Singular { input: f64 },
}
