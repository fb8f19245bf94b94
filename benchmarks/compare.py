#!/usr/bin/env python3
"""Peer comparison: the thesis scenario run by fourbar, MuJoCo, Pinocchio and plain numpy.

Run it with ``scripts/compare`` (creates a venv under target/, installs the peers from PyPI
and the fourbar binding from crates/py, then runs this file); see benchmarks/README.md.

The scenario every tool runs (thesis 5.1, docs/model.md conventions):

* robot: Table 2.1 in SI, "up" assembly, horizontal plane (gravity along the joint axes);
* trajectory: the 3-s ILC cycle (dwell 0.5 s at 0, poly7 move 0 -> pi in 0.5 s, dwell 1 s,
  move back in 0.5 s, dwell 0.5 s), repeated back to back (state carries over);
* controller: PID computed torque, Tr = 0.25 s (lambda = 6.27/Tr, Kp = 3 lambda^2,
  Ki = lambda^3, Kd = 3 lambda), on the closed-form model with +0.001 kg m^2 on link 1's
  inertia; sampled at 1 kHz from the exact plant state, torque held over the period (ZOH);
  integral advanced by forward Euler after each evaluation;
* plant: each tool's own dynamics of the robot, stepped 1 ms at a time by classic RK4 (for
  MuJoCo its built-in RK4; for the others a hand-written RK4 around the tool's dynamics);
* cases: computed torque alone ("ct", 1 cycle and K cycles), and P-type ILC kp = 0.5 with
  serial position injection, no Q filter, no watchdog ("ilc-p", K cycles): the learned
  correction a_{k+1}[i] = a_k[i] + kp (theta_d[i] - theta[i]) is added to the position
  reference, as thesis eq 4.1.

Each tool's theta1 at every sample is compared with fourbar's before its time counts; the
wall time per simulated second is reported with the ratio to fourbar.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import re
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

# Table 2.1 (SI).
D1, D2, D3, L = 0.06858, 0.149225, 0.1143, 0.149225
LC1, LC2, LC3 = 0.029748, 0.0746125, 0.05354
M1, M2, M3 = 0.088, 0.166, 0.138
I1, I2, I3 = 6.449e-5, 4.63e-4, 2.265e-4
DI1 = 0.001  # the controller's model error on link 1's inertia (thesis 5.1.2)

TR = 0.25
LAM = 6.27 / TR
KP, KI, KD = 3 * LAM**2, LAM**3, 3 * LAM
H = 1e-3
CYCLE_S = 3.0
N = 3000  # samples per cycle
ILC_KP = 0.5

# Agreement with fourbar required before a tool's time counts (max |theta1 difference| over
# the whole run, rad). Fixed before running: 1e-9 for the same closed form and integrator
# (only round-off may differ); 1e-6 for tools with their own multibody formulation or
# integrator (1e-4 of the 1e-2 rad RMS tracking error of computed torque alone).
TOL_SAME = 1e-9
TOL_MULTIBODY = 1e-6


# ---------------------------------------------------------------------------------------------
# Trajectory: the thesis ILC cycle (docs/model.md: 6.3.1 corrected; eq 2.65-2.74 corrected).


def poly7(t: float, th0: float, thf: float, tf: float) -> tuple[float, float, float]:
    s = min(max(t / tf, 0.0), 1.0)
    d = thf - th0
    s2 = s * s
    s3 = s2 * s
    s4 = s3 * s
    pos = th0 + d * s4 * (35.0 - 84.0 * s + 70.0 * s2 - 20.0 * s3)
    vel = d / tf * s3 * (140.0 - 420.0 * s + 420.0 * s2 - 140.0 * s3)
    acc = d / (tf * tf) * s2 * (420.0 - 1680.0 * s + 2100.0 * s2 - 840.0 * s3)
    return pos, vel, acc


def cycle_reference(t: float) -> tuple[float, float, float]:
    """(theta_d, theta_d', theta_d'') at time t within the 3-s cycle."""
    td, mv = 0.5, 0.5
    if t < td:
        return 0.0, 0.0, 0.0
    if t < td + mv:
        return poly7(t - td, 0.0, math.pi, mv)
    if t < td + mv + 2 * td:
        return math.pi, 0.0, 0.0
    if t < td + 2 * mv + 2 * td:
        return poly7(t - (td + mv + 2 * td), math.pi, 0.0, mv)
    return 0.0, 0.0, 0.0


REFERENCE = [cycle_reference(i * H) for i in range(N)]


# ---------------------------------------------------------------------------------------------
# (d) The closed-form model in plain Python: circle intersection for the position, the
# differentiated loop closure solved as a 2x2 system for the ratios, and the reduced dynamics
# from the centres of mass (M = sum m |dc/dtheta1|^2 + I (dphi/dtheta1)^2,
# F = theta1'^2 sum m dc/dtheta1 . d2c/dtheta1^2 + I dphi dphi'): a formulation independent
# of fourbar-core's projected one, so agreement checks both.


def assemble(th1: float) -> tuple[float, float, float, float]:
    """(cos phi2, sin phi2, cos theta3, sin theta3) of the up assembly at theta1."""
    c1, s1 = math.cos(th1), math.sin(th1)
    bx, by = D1 * c1, D1 * s1
    dx, dy = -L - bx, -by  # B -> P
    rho2 = dx * dx + dy * dy
    rho = math.sqrt(rho2)
    a = (D2 * D2 - D3 * D3 + rho2) / (2.0 * rho)  # distance from B along B->P
    h = math.sqrt(D2 * D2 - a * a)
    ux, uy = dx / rho, dy / rho
    # up branch: C on the side of the normal (uy, -ux) (above the ground line at theta1 = 0)
    cx = bx + a * ux + h * uy
    cy = by + a * uy - h * ux
    return (cx - bx) / D2, (cy - by) / D2, (cx + L) / D3, cy / D3


def reduced_coefficients(th1: float, i1: float) -> tuple[float, float]:
    """(M_bar(theta1), F_bar / theta1_dot^2) for link-1 inertia i1."""
    c1, s1 = math.cos(th1), math.sin(th1)
    c2, s2, c3, s3 = assemble(th1)
    # d/dtheta1 of d1 e(t1) + d2 e(phi2) - d3 e(t3) = 0: A [phi2'; t3'] = -d1 e_perp(t1),
    # A = [d2 e_perp(phi2), -d3 e_perp(t3)], e_perp(a) = (-sin a, cos a).
    a11, a12 = -D2 * s2, D3 * s3
    a21, a22 = D2 * c2, -D3 * c3
    det = a11 * a22 - a12 * a21
    r1, r2 = D1 * s1, -D1 * c1
    p2 = (r1 * a22 - a12 * r2) / det
    t3 = (a11 * r2 - a21 * r1) / det
    # second derivative: A [phi2''; t3''] = d1 e(t1) + d2 e(phi2) phi2'^2 - d3 e(t3) t3'^2
    r1 = D1 * c1 + D2 * c2 * p2 * p2 - D3 * c3 * t3 * t3
    r2 = D1 * s1 + D2 * s2 * p2 * p2 - D3 * s3 * t3 * t3
    p2d = (r1 * a22 - a12 * r2) / det
    t3d = (a11 * r2 - a21 * r1) / det
    # centres of mass: first and second derivatives with respect to theta1
    v1 = (-LC1 * s1, LC1 * c1)
    w1 = (-LC1 * c1, -LC1 * s1)
    v2 = (-D1 * s1 - LC2 * s2 * p2, D1 * c1 + LC2 * c2 * p2)
    w2 = (-D1 * c1 - LC2 * (c2 * p2 * p2 + s2 * p2d), -D1 * s1 + LC2 * (-s2 * p2 * p2 + c2 * p2d))
    v3 = (-LC3 * s3 * t3, LC3 * c3 * t3)
    w3 = (-LC3 * (c3 * t3 * t3 + s3 * t3d), LC3 * (-s3 * t3 * t3 + c3 * t3d))
    m = (
        M1 * (v1[0] ** 2 + v1[1] ** 2) + i1
        + M2 * (v2[0] ** 2 + v2[1] ** 2) + I2 * p2 * p2
        + M3 * (v3[0] ** 2 + v3[1] ** 2) + I3 * t3 * t3
    )
    f = (
        M1 * (v1[0] * w1[0] + v1[1] * w1[1])
        + M2 * (v2[0] * w2[0] + v2[1] * w2[1]) + I2 * p2 * p2d
        + M3 * (v3[0] * w3[0] + v3[1] * w3[1]) + I3 * t3 * t3d
    )
    return m, f


def assembled_q(th1: float) -> tuple[float, float, float]:
    """(theta1, theta2 relative to link 1, theta3 absolute) of the up assembly."""
    c2, s2, c3, s3 = assemble(th1)
    c1, s1 = math.cos(th1), math.sin(th1)
    # theta2 = phi2 - theta1, from e(theta1) x e(phi2) and e(theta1) . e(phi2)
    return th1, math.atan2(c1 * s2 - s1 * c2, c1 * c2 + s1 * s2), math.atan2(s3, c3)


# ---------------------------------------------------------------------------------------------
# The controller, identical for every tool but fourbar (which runs its own, in Rust).


class Controller:
    """PID computed torque on the perturbed closed-form model, sampled, with P-type ILC."""

    def __init__(self, learn: bool) -> None:
        self.integral = 0.0
        self.learn = learn
        self.correction = [0.0] * N
        self.errors = [0.0] * N

    def torque(self, i: int, th: float, thd: float) -> float:
        rp, rv, ra = REFERENCE[i]
        self.errors[i] = rp - th
        rp += self.correction[i]
        e = rp - th
        u = ra + KP * e + KI * self.integral + KD * (rv - thd)
        m, f = reduced_coefficients(th, I1 + DI1)
        self.integral += e * H
        return m * u + f * thd * thd

    def end_cycle(self) -> None:
        if self.learn:
            c, e = self.correction, self.errors
            for i in range(N):
                c[i] += ILC_KP * e[i]


def rk4(f, x, h):
    k1 = f(x)
    k2 = f([x[j] + 0.5 * h * k1[j] for j in range(len(x))])
    k3 = f([x[j] + 0.5 * h * k2[j] for j in range(len(x))])
    k4 = f([x[j] + h * k3[j] for j in range(len(x))])
    return [x[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]) for j in range(len(x))]


# ---------------------------------------------------------------------------------------------
# The runs. Each returns (theta1 at every sample as a K x N array, wall seconds, notes).


@dataclass
class Run:
    tool: str
    case: str
    cycles: int
    wall_s: float
    theta: np.ndarray | None
    integrator: str
    notes: str = ""
    plant_only_s: float | None = None
    extra: dict = field(default_factory=dict)


def fourbar_run(case: str, cycles: int) -> Run:
    import fourbar

    if case == "ct":
        ilc_section: dict = {"law": "none"}
    else:
        ilc_section = {"law": "p", "kp": ILC_KP, "injection": "serial_position",
                       "q_filter": "none", "watchdog": {"enabled": False}}
    sections = dict(
        controller={"law": "pid", "response_time_s": TR,
                    "model_error": {"link1_inertia_offset_kgm2": DI1, "inertia_scale": 1.0}},
        ilc=ilc_section,
        simulation={"period_s": H, "integrator": "rk4", "substeps": 1, "timing": "sampled",
                    "operation": "continuous"},
    )
    # Timing: the run as a Python user calls it, without keeping the series (median of 3).
    walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        r = fourbar.simulate(iterations=cycles, **sections)
        walls.append(time.perf_counter() - t0)
        assert r.completed_iterations == cycles
    # The same run timed inside Rust (no Python objects built), for the binding's overhead.
    timed = dict(sections, simulation=dict(sections["simulation"], iterations=cycles))
    rust = fourbar._fourbar._bench_simulate_rust(None, timed, False, 3)
    r = fourbar.simulate(iterations=cycles, keep_series=True, **sections)
    theta = np.asarray(r.series["theta_rad"]).reshape(cycles, N)
    return Run("fourbar", case, cycles, statistics.median(walls), theta, "RK4 1 ms (Rust)",
               notes="fourbar.simulate() called from Python (median of 3): the reference of the ratios",
               extra={"rust_s": statistics.median(rust)})


def numpy_run(case: str, cycles: int) -> Run:
    ctrl = Controller(learn=case != "ct")
    th, thd = 0.0, 0.0
    theta = np.empty((cycles, N))
    t0 = time.perf_counter()
    for k in range(cycles):
        row = theta[k]
        for i in range(N):
            row[i] = th
            tau = ctrl.torque(i, th, thd)

            def f(x, tau=tau):
                m, c = reduced_coefficients(x[0], I1)
                return [x[1], (tau - c * x[1] * x[1]) / m]

            th, thd = rk4(f, [th, thd], H)
        ctrl.end_cycle()
    wall = time.perf_counter() - t0
    return Run("numpy (plain Python)", case, cycles, wall, theta, "RK4 1 ms (Python)",
               notes="closed form in Python floats (math), numpy only to store the series")


def scipy_run(case: str, cycles: int) -> Run:
    from scipy.integrate import solve_ivp

    ctrl = Controller(learn=case != "ct")
    x = [0.0, 0.0]
    theta = np.empty((cycles, N))
    t0 = time.perf_counter()
    for k in range(cycles):
        row = theta[k]
        for i in range(N):
            row[i] = x[0]
            tau = ctrl.torque(i, x[0], x[1])

            def f(_t, y, tau=tau):
                m, c = reduced_coefficients(y[0], I1)
                return [y[1], (tau - c * y[1] * y[1]) / m]

            sol = solve_ivp(f, (0.0, H), x, method="DOP853", rtol=1e-12, atol=1e-14)
            x = [float(sol.y[0, -1]), float(sol.y[1, -1])]
        ctrl.end_cycle()
    wall = time.perf_counter() - t0
    return Run("scipy solve_ivp", case, cycles, wall, theta,
               "DOP853 adaptive (rtol 1e-12) restarted every 1-ms period (the thesis's ode8 analogue)",
               notes="closed form in Python as numpy; scipy.integrate.solve_ivp per control period")


def mujoco_model_xml() -> str:
    q0 = assembled_q(0.0)
    # The loop is closed by <connect> between two sites that coincide in the assembled pose.
    # The equality constraint is soft in MuJoCo; solref/solimp below are the stiffest that
    # stay stable at 1 ms (time constant 2 steps, impedance near 1).
    return f"""
<mujoco model="fourbar">
  <compiler angle="radian"/>
  <option timestep="{H}" integrator="RK4" gravity="0 0 0">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="link1">
      <joint name="j1" type="hinge" axis="0 0 1"/>
      <inertial pos="{LC1} 0 0" mass="{M1}" diaginertia="{I1} {I1} {I1}"/>
      <body name="link2" pos="{D1} 0 0">
        <joint name="j2" type="hinge" axis="0 0 1"/>
        <inertial pos="{LC2} 0 0" mass="{M2}" diaginertia="{I2} {I2} {I2}"/>
        <site name="c_on_2" pos="{D2} 0 0"/>
      </body>
    </body>
    <body name="link3" pos="{-L} 0 0">
      <joint name="j3" type="hinge" axis="0 0 1"/>
      <inertial pos="{LC3} 0 0" mass="{M3}" diaginertia="{I3} {I3} {I3}"/>
      <site name="c_on_3" pos="{D3} 0 0"/>
    </body>
  </worldbody>
  <equality>
    <connect site1="c_on_2" site2="c_on_3" solref="{2 * H} 1" solimp="0.9999 0.9999 0.001 0.5 2"/>
  </equality>
  <actuator>
    <motor name="m1" joint="j1" gear="1"/>
  </actuator>
  <keyframe>
    <key name="assembled" qpos="{q0[0]} {q0[1]} {q0[2]}"/>
  </keyframe>
</mujoco>
"""


def mujoco_run(case: str, cycles: int) -> Run:
    import mujoco

    model = mujoco.MjModel.from_xml_string(mujoco_model_xml())
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    ctrl = Controller(learn=case != "ct")
    theta = np.empty((cycles, N))
    taus = np.empty((cycles, N))
    qpos, qvel, u = data.qpos, data.qvel, data.ctrl
    step = mujoco.mj_step
    t0 = time.perf_counter()
    for k in range(cycles):
        row, trow = theta[k], taus[k]
        for i in range(N):
            th = float(qpos[0])
            row[i] = th
            tau = ctrl.torque(i, th, float(qvel[0]))
            trow[i] = tau
            u[0] = tau
            step(model, data)
        ctrl.end_cycle()
    wall = time.perf_counter() - t0
    sid = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n) for n in ("c_on_2", "c_on_3")]
    residual = float(np.linalg.norm(data.site_xpos[sid[0]] - data.site_xpos[sid[1]]))
    # MuJoCo alone: the same torques replayed open loop reproduce the same run (deterministic).
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    flat = taus.ravel()
    t0 = time.perf_counter()
    for tau in flat:
        u[0] = tau
        step(model, data)
    plant_only = time.perf_counter() - t0
    return Run("MuJoCo", case, cycles, wall, theta, "MuJoCo RK4 1 ms",
               notes="plant: MuJoCo (loop closed by <connect>, soft constraint solref "
                     f"{2 * H} s, impedance 0.9999, MuJoCo's maximum); loop-closure residual at the "
                     f"end {residual:.1e} m; controller: the closed-form model in Python (as numpy)",
               plant_only_s=plant_only)


def pinocchio_run(case: str, cycles: int) -> Run:
    import pinocchio as pin

    model = pin.Model()
    model.gravity.linear[:] = 0.0

    def inertia(m, lc, i):
        return pin.Inertia(m, np.array([lc, 0.0, 0.0]), np.diag([i, i, i]))

    j1 = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "j1")
    model.appendBodyToJoint(j1, inertia(M1, LC1, I1), pin.SE3.Identity())
    j2 = model.addJoint(j1, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([D1, 0.0, 0.0])), "j2")
    model.appendBodyToJoint(j2, inertia(M2, LC2, I2), pin.SE3.Identity())
    j3 = model.addJoint(0, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([-L, 0.0, 0.0])), "j3")
    model.appendBodyToJoint(j3, inertia(M3, LC3, I3), pin.SE3.Identity())
    data = model.createData()
    # Loop closure: point C on link 2 coincides with point C on link 3 (3-D point constraint;
    # its z row is redundant in the plane, which the proximal solver tolerates).
    cm = pin.RigidConstraintModel(
        pin.ContactType.CONTACT_3D, model,
        j2, pin.SE3(np.eye(3), np.array([D2, 0.0, 0.0])),
        j3, pin.SE3(np.eye(3), np.array([D3, 0.0, 0.0])),
        pin.ReferenceFrame.LOCAL,
    )
    # No Baumgarte stabilisation (Pinocchio's default gains are 0): the acceleration-level
    # constraint is exact, and RK4 at 1 ms keeps the position drift at the level checked
    # below (the closure residual is reported).
    cms = pin.StdVec_RigidConstraintModel()
    cms.append(cm)
    cds = pin.StdVec_RigidConstraintData()
    cds.append(cm.createData())
    pin.initConstraintDynamics(model, data, cms, cds)
    prox = pin.ProximalSettings(1e-12, 1e-10, 20)
    tau = np.zeros(3)

    def f(x):
        q, v = x[:3], x[3:]
        a = pin.constraintDynamics(model, data, q, v, tau, cms, cds, prox)
        return np.concatenate([v, a])

    ctrl = Controller(learn=case != "ct")
    x = np.array(list(assembled_q(0.0)) + [0.0, 0.0, 0.0])
    theta = np.empty((cycles, N))
    t0 = time.perf_counter()
    for k in range(cycles):
        row = theta[k]
        for i in range(N):
            th = float(x[0])
            row[i] = th
            tau[0] = ctrl.torque(i, th, float(x[3]))
            k1 = f(x)
            k2 = f(x + 0.5 * H * k1)
            k3 = f(x + 0.5 * H * k2)
            k4 = f(x + H * k3)
            x = x + H / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        ctrl.end_cycle()
    wall = time.perf_counter() - t0
    pin.forwardKinematics(model, data, x[:3])
    tip = np.array([D2, 0.0, 0.0]), np.array([D3, 0.0, 0.0])
    residual = float(np.linalg.norm(data.oMi[j2].act(tip[0]) - data.oMi[j3].act(tip[1])))
    return Run("Pinocchio", case, cycles, wall, theta, "RK4 1 ms (Python) around pin.constraintDynamics",
               notes="plant: pin.constraintDynamics (3-D loop-closure constraint, proximal "
                     "solver, no Baumgarte); controller: the closed-form model in Python; "
                     f"loop-closure residual at the end {residual:.1e} m")


# ---------------------------------------------------------------------------------------------


def machine() -> str:
    cpu = "unknown CPU"
    try:
        m = re.search(r"^model name\s*:\s*(.+)$", Path("/proc/cpuinfo").read_text(), re.M)
        cpu = m.group(1) if m else cpu
    except OSError:
        pass
    return f"{os.cpu_count()} CPUs ({cpu}), {platform.system()} {platform.release()}, Python {platform.python_version()}"


def load() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "n/a"


def versions() -> str:
    out = []
    for mod, name in (("fourbar", "fourbar"), ("mujoco", "mujoco"), ("pinocchio", "pin"),
                      ("numpy", "numpy")):
        try:
            m = __import__(mod)
            out.append(f"{name} {getattr(m, '__version__', '?')}")
        except Exception:  # noqa: BLE001 - a missing peer is reported, not fatal
            out.append(f"{name} (not installed)")
    return ", ".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cycles", type=int, default=10, help="K, cycles of the long runs (default 10)")
    ap.add_argument("--tools", default="fourbar,numpy,scipy,mujoco,pinocchio")
    ap.add_argument("--cases", default="ct1,ct,ilc-p")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "RESULTS.md")
    args = ap.parse_args()
    tools = args.tools.split(",")
    runners = {"fourbar": fourbar_run, "numpy": numpy_run, "scipy": scipy_run,
               "mujoco": mujoco_run, "pinocchio": pinocchio_run}
    tolerance = {"fourbar": 0.0, "fourbar (Rust runner alone)": 0.0, "numpy": TOL_SAME, "scipy": TOL_MULTIBODY,
                 "mujoco": TOL_MULTIBODY, "pinocchio": TOL_MULTIBODY}
    cases = []
    for c in args.cases.split(","):
        if c == "ct1":
            cases.append(("ct", 1))
        elif c == "ct":
            cases.append(("ct", args.cycles))
        elif c == "ilc-p":
            cases.append(("ilc-p", args.cycles))
    load_start = load()
    print(f"machine: {machine()}\nload average at start: {load_start}\n{versions()}", flush=True)
    rows = []
    for case, cycles in cases:
        ref = None
        for tool in ["fourbar"] + [t for t in tools if t != "fourbar"]:
            if tool not in tools and tool != "fourbar":
                continue
            if tool == "scipy" and cycles > 1:
                continue  # ~4 s of wall time per simulated second: the one-cycle case shows it
            try:
                r = runners[tool](case, cycles)
            except Exception as e:  # noqa: BLE001 - a tool that fails is reported as such
                print(f"{tool} {case} x{cycles}: FAILED: {type(e).__name__}: {e}", flush=True)
                rows.append((tool, case, cycles, None, None, None, f"failed: {type(e).__name__}: {e}", load()))
                continue
            if tool == "fourbar":
                ref = r
                diff = 0.0
            else:
                diff = float(np.max(np.abs(r.theta - ref.theta)))
            ok = diff <= tolerance[tool]
            sim_s = cycles * CYCLE_S
            per = r.wall_s / sim_s
            ratio = r.wall_s / ref.wall_s
            note = r.notes
            if r.plant_only_s is not None:
                note += f"; plant alone (torques replayed) {r.plant_only_s / sim_s * 1e3:.2f} ms per simulated s"
            rms_last = float(np.sqrt(np.mean((np.array([p for p, _, _ in REFERENCE]) - r.theta[-1]) ** 2)))
            print(f"{tool:10} {case:6} x{cycles:<3} wall {r.wall_s:9.4f} s  {per * 1e3:9.3f} ms/sim-s  "
                  f"ratio {ratio:8.1f}  max|dtheta| {diff:.2e} (tol {tolerance[tool]:.0e}) "
                  f"{'agrees' if ok else 'DISAGREES'}  RMS(last) {rms_last:.3e}", flush=True)
            rows.append((tool, case, cycles, r, diff, ok, note, load()))
            if tool == "fourbar":
                # The same runs timed inside Rust: the binding's cost (config parsing, result
                # arrays) removed.
                rust = Run("fourbar (Rust runner alone)", case, cycles, r.extra["rust_s"], r.theta,
                           r.integrator, notes="fourbar's runner timed inside Rust (median of 3), "
                           "no Python objects built; same run as fourbar")
                rows.append((rust.tool, case, cycles, rust, 0.0, True, rust.notes, load()))
    load_end = load()
    write_results(args.out, rows, tolerance, load_start, load_end)
    print(f"written {args.out}")
    return 0


def write_results(path: Path, rows, tolerance, load_start: str, load_end: str) -> None:
    lines = [
        "# Peer comparison: the thesis scenario",
        "",
        f"Generated by `scripts/compare` (benchmarks/compare.py) on {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.",
        "",
        f"- machine: {machine()}",
        f"- load average (1, 5, 15 min) at start {load_start}, at end {load_end} (a shared 2-core machine: other jobs ran)",
        f"- versions: {versions()}",
        "- scenario: Table 2.1 robot; the 3-s ILC cycle; PID computed torque Tr = 0.25 s on the model with "
        "+0.001 kg·m² on link 1, sampled at 1 kHz with zero-order hold; RK4 at 1 ms; continuous operation",
        "- `ct`: computed torque alone; `ilc-p`: plus P-type ILC kp = 0.5, serial position injection, no Q, no watchdog",
        "- agreement: max |θ1 − θ1(fourbar)| over every sample of the run, required before a time counts",
        "",
        "| tool | case | cycles | wall time | per simulated second | ratio to fourbar | max abs θ1 diff (rad) | tolerance | agrees | load (1 min) |",
        "|---|---|---:|---:|---:|---:|---:|---:|---|---:|",
    ]
    notes = []
    for tool, case, cycles, r, diff, ok, note, ld in rows:
        if r is None:
            lines.append(f"| {tool} | {case} | {cycles} | — | — | — | — | — | failed | {ld.split()[0]} |")
            notes.append(f"- {tool}, {case}: {note}")
            continue
        ref = next(x[3] for x in rows if x[0] == "fourbar" and x[1] == case and x[2] == cycles)
        tol = tolerance.get(tool, TOL_MULTIBODY)
        per = r.wall_s / (cycles * CYCLE_S)
        time_cell = f"{r.wall_s:.4g} s" if ok else f"({r.wall_s:.4g} s, not counted)"
        per_cell = f"{per * 1e3:.3g} ms" if ok else "—"
        ratio_cell = f"{r.wall_s / ref.wall_s:.3g}×" if ok else "—"
        lines.append(
            f"| {tool} | {case} | {cycles} | {time_cell} | {per_cell} | {ratio_cell} | {diff:.2e} | "
            f"{tol:.0e} | {'yes' if ok else '**no**'} | {ld.split()[0]} |"
        )
        notes.append(f"- {tool}, {case} ×{cycles}: {r.integrator}. {note}")
    lines += ["", "Notes:", ""] + sorted(set(notes), key=notes.index) + [""]
    path.write_text("\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())
