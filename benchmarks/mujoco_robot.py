"""A tracked robot on a rigid-body physics engine with contacts (MuJoCo), to check trackan's
predictions against physics that trackan's own simulator does not share.

Same API shape as `indep_robot` (``MjRobot`` / ``draw`` / ``references`` / ``drive`` /
``effective_drive``), so a benchmark can use either physics:

    from mujoco_robot import MjRobot, draw, drive, effective_drive, references

The physics (all in MuJoCo except the motors):

* a box chassis on a free joint, with two rows of ``wheels`` road wheels (cylinders on hinge
  joints, all of the sprocket radius) spread over the contact length; each side's wheels turn as
  one track: the rearmost wheel of a side is the sprocket (the driven joint, carrying the
  reflected rotor, gearbox and track-belt inertia as joint armature) and every other wheel of
  that side is tied to it by a joint equality constraint (``q_i = q_sprocket``);
* soft contacts (solref/solimp, see `_xml`), ground friction μ on a plane, a wet patch of lower
  μ (a 3 mm box on the plane), a low hummock (a buried sphere) and a ridge across the path (a
  buried capsule), placed along the references' kinematic path; rolling resistance as MuJoCo
  rolling resistance a force ``c_rr·M·g·tanh(v/0.02)`` on the chassis against its forward
  speed (MuJoCo's own rolling friction, condim 6, made the wheels creep 3–6 % and chatter);
* one DC motor per side outside MuJoCo, integrated on every MuJoCo step (exactly, for the
  armature current with ω held over the step): ``L di/dt = u − R i − k_e·N·ω``, torque on the
  sprocket ``N·k_t·i − b·ω − τ_c·tanh(ω/ω_c)`` applied as a joint force (``qfrc_applied``; the
  reaction acts on the chassis, as a motor mounted in the hull does);
* the command clipped at ±u_max and delayed ``delay`` seconds (a delay line on MuJoCo steps);
* sensors: an incremental encoder on the motor shaft (``cpr`` counts per motor revolution, ω the
  counts differenced over the control period), body forward speed (velocimeter in the chassis
  frame) and a gyro, each with white noise, and the chassis position.

The controllers are trackan's plain-Python step objects: what is predicted, not the robot.
"""

from __future__ import annotations

import math
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import mujoco
import numpy as np
import pandas as pd

from trackan.control import coerce_gains, make_step
from trackan.run import FieldRun, ImportReport, RunMeta, VehicleGeometry

sys.path.insert(0, str(Path(__file__).parent))

from indep_robot import references as _indep_references

SIDES = ("left", "right")


@dataclass(frozen=True)
class MjRobot:
    """The robot's physics and sensors (SI; volts for the drive). Per-side motor constants are
    ``*_l`` / ``*_r``; every torque and inertia is at the sprocket unless named otherwise."""

    # geometry and masses
    mass: float = 45.0  # total [kg] (chassis + wheels)
    radius: float = 0.095  # sprocket / road-wheel radius [m]
    gauge: float = 0.48  # track gauge [m]
    length: float = 0.55  # contact length: first to last axle [m]
    wheels: int = 5  # road wheels per side
    susp_sag: float = 0.012  # static deflection of each road wheel's spring [m]
    susp_zeta: float = 0.4  # its damping ratio (on the body's share per wheel)
    wheel_mass: float = 0.6  # per road wheel [kg]
    wheel_width: float = 0.06  # [m]
    belt_mass: float = 3.0  # track belt per side [kg]: inertia belt_mass·r² on the sprocket
    # motors and gearbox
    gear: float = 25.0  # N
    rotor_inertia: float = 1.2e-4  # motor rotor [kg·m²] (reflected ×N²)
    gear_inertia: float = 0.004  # gearbox output + sprocket hub [kg·m²]
    k_l: float = 0.040  # k_t = k_e [N·m/A] = [V·s/rad], left motor
    k_r: float = 0.044
    res_l: float = 0.22  # armature resistance [Ω]
    res_r: float = 0.20
    ind_l: float = 0.00055  # armature inductance [H]
    ind_r: float = 0.00050
    visc_l: float = 0.30  # gearbox viscous friction [N·m·s/rad]
    visc_r: float = 0.33
    coul_l: float = 0.45  # gearbox Coulomb friction [N·m]
    coul_r: float = 0.40
    coul_w: float = 0.05  # smoothing width of sign(ω) [rad/s]
    i_rated: float = 12.0  # rated armature current [A] (for describe())
    delay: float = 0.001  # command delay [s]
    u_max: float = 24.0
    # ground
    mu: float = 0.7  # dry ground friction
    mu_wet: float = 0.38  # wet patch friction
    c_rr: float = 0.03  # rolling resistance per unit weight (a force on the body against v)
    wet_at: tuple[float, float] = (1.2, 2.8)  # wet patch along the path [m]
    wet2_at: tuple[float, float] = (9.3, 10.5)  # second wet patch (in the right turn) [m]
    hummock_at: float = 3.4  # [m along the path]
    hummock_h: float = 0.03  # [m]
    ridge_at: float = 7.5  # [m along the path]
    ridge_h: float = 0.025  # [m]
    obstacles: bool = True  # False: flat dry ground only (open-loop checks)
    stand: bool = False  # True: the chassis fixed 0.2 m up, tracks spinning free (bench test)
    solref: tuple[float, float] = (0.015, 1.0)  # contact time constant [s], damping ratio
    # sensors
    cpr: int = 1024  # encoder counts per motor revolution
    omega_noise: float = 0.0  # extra white noise on ω [rad/s]
    v_noise: float = 0.01  # [m/s]
    gyro_noise: float = 0.004  # [rad/s]
    # integration
    h: float = 0.001  # MuJoCo timestep [s]
    settle: float = 0.4  # settling before the log starts [s]

    def side(self, s: str) -> dict[str, float]:
        """One side's motor constants: k, res, ind, visc, coul."""
        x = s[0]
        return {k: getattr(self, f"{k}_{x}") for k in ("k", "res", "ind", "visc", "coul")}

    def describe(self) -> str:
        ml, nl = effective_drive(self, "left")
        mr, nr = effective_drive(self, "right")
        return (f"MjRobot {self.mass:.1f} kg, r {self.radius:.3f} m, gauge {self.gauge:.2f} m, "
                f"L {self.length:.2f} m, {self.wheels} wheels/side, N {self.gear:.1f}, "
                f"k {self.k_l:.4f}/{self.k_r:.4f}, R {self.res_l:.3f}/{self.res_r:.3f} Ω, "
                f"L/R {1e3 * self.ind_l / self.res_l:.1f}/{1e3 * self.ind_r / self.res_r:.1f} ms, "
                f"μ {self.mu:.2f} (wet {self.mu_wet:.2f}), delay {1e3 * self.delay:.1f} ms, "
                f"cpr {self.cpr}; m {ml:.4f}/{mr:.4f}, n {nl:.3f}/{nr:.3f}")


def drive_inertia(rb: MjRobot) -> float:
    """J of one side at the sprocket [kg·m²]: rotor·N² + gearbox/hub + belt·r² (the sprocket
    joint's armature) plus every road wheel's own spin inertia ½·m_w·r² (they turn with it)."""
    return (rb.rotor_inertia * rb.gear ** 2 + rb.gear_inertia + rb.belt_mass * rb.radius ** 2
            + rb.wheels * 0.5 * rb.wheel_mass * rb.radius ** 2)


def effective_drive(rb: MjRobot, side: str) -> tuple[float, float]:
    """The drive's (m, n) in trackan's units, from ``J dω/dt = N k i − b ω − τ_c sgn ω − r F``
    with the quasi-static current ``i = (u − k N ω)/R`` (L/R neglected) and divided by N k/R:

        m = J·R/(N·k)   [V·s²/rad],    n = N·k + b·R/(N·k)   [V·s/rad],

    J = `drive_inertia` (rotor, gearbox, belt, wheels; not the body). The rest,
    ``d = R/(N k)·(τ_c·sgn ω + r·F)``, is the load (`load_gain`, `coulomb_volts`)."""
    c = rb.side(side)
    nk = rb.gear * c["k"]
    return drive_inertia(rb) * c["res"] / nk, nk + c["visc"] * c["res"] / nk


def load_gain(rb: MjRobot, side: str) -> float:
    """G: volts of drive load per newton of track force, r·R/(N·k) [V/N]."""
    c = rb.side(side)
    return rb.radius * c["res"] / (rb.gear * c["k"])


def coulomb_volts(rb: MjRobot, side: str) -> float:
    """The gearbox Coulomb friction in volts, R·τ_c/(N·k) [V]."""
    c = rb.side(side)
    return c["res"] * c["coul"] / (rb.gear * c["k"])


def m_eff(rb: MjRobot, side: str) -> float:
    """What a straight-driving log identifies: m + G·M·r/2 (half the vehicle's mass on each
    track, no slip)."""
    return effective_drive(rb, side)[0] + load_gain(rb, side) * rb.mass * rb.radius / 2


def draw(rng: np.random.Generator) -> MjRobot:
    """A random robot over ranges a field engineer meets: mass 25–60 kg, r 0.07–0.12 m, gauge
    0.4–0.6 m, contact length 0.4–0.7 m, 4–6 wheels per side, gear 15–40, L/R 1–5 ms, the right
    motor's k and R 5–20 % off the left's, gearbox Coulomb friction 3–8 % of rated torque,
    μ 0.5–0.8 (wet 0.3–0.45), delay 0–2 ms, 512–4096 counts per motor revolution. Motor constants
    are drawn from a drive time constant and n; draws whose drive leaves trackan's realistic range
    (m 0.02–0.12, n 0.5–2) or which would need more than 16 V for 0.55 m/s on the flat are
    redrawn."""
    while True:
        mass = rng.uniform(25, 60)
        r = rng.uniform(0.07, 0.12)
        nw = int(rng.integers(4, 7))
        gear = rng.uniform(15, 40)
        n_tgt = rng.uniform(0.8, 1.9)
        k = n_tgt / gear  # N·k ≈ n (the viscous part adds a few %)
        res = rng.uniform(0.05, 0.2)
        tau_e = rng.uniform(0.001, 0.005)
        wm = rng.uniform(0.3, 0.8)
        belt = rng.uniform(2.0, 5.0)
        rotor = rng.uniform(5e-5, 5e-4)
        gi = rng.uniform(0.005, 0.03)
        i_rated = 0.12 * 24.0 / res  # ~12 % of the stall current
        fc = rng.uniform(0.03, 0.08) * gear * k * i_rated
        visc = rng.uniform(0.03, 0.1) * (gear * k) ** 2 / res  # 3–10 % of N k in n
        a_k = rng.uniform(0.05, 0.2) * rng.choice((-1, 1))
        a_r = rng.uniform(0.05, 0.2) * rng.choice((-1, 1))
        rb = MjRobot(
            mass=mass, radius=r, gauge=rng.uniform(0.4, 0.6), length=rng.uniform(0.4, 0.7),
            wheels=nw, wheel_mass=wm, wheel_width=rng.uniform(0.04, 0.08), belt_mass=belt,
            gear=gear, rotor_inertia=rotor, gear_inertia=gi,
            k_l=k, k_r=k * (1 + a_k), res_l=res, res_r=res * (1 + a_r),
            ind_l=tau_e * res, ind_r=tau_e * res * (1 + a_r) * rng.uniform(0.9, 1.1),
            visc_l=visc, visc_r=visc * rng.uniform(0.85, 1.15),
            coul_l=fc, coul_r=fc * rng.uniform(0.8, 1.2), i_rated=i_rated,
            delay=rng.uniform(0.0, 0.002), mu=rng.uniform(0.5, 0.8),
            mu_wet=rng.uniform(0.3, 0.45), c_rr=rng.uniform(0.02, 0.05),
            hummock_h=rng.uniform(0.02, 0.04), ridge_h=rng.uniform(0.015, 0.035),
            cpr=int(rng.choice((512, 1024, 2048, 4096))),
            omega_noise=rng.uniform(0.0, 0.01))
        ok = True
        for s in SIDES:
            m, n = effective_drive(rb, s)
            w = 0.55 / r
            # flat-ground volts at 0.55 m/s: n·ω + friction + rolling resistance
            u = n * w + coulomb_volts(rb, s) + load_gain(rb, s) * rb.c_rr * mass * 9.81 / 2
            ok = (ok and 0.015 <= m <= 0.08 and 0.5 <= n <= 2.0 and u < 16.0
                  and 0.03 <= m_eff(rb, s) <= 0.12)
        if ok:
            return rb


def references(duration: float = 40.0, dt: float = 0.01, speed: float = 0.55,
               rb: MjRobot = MjRobot()) -> dict[str, np.ndarray]:
    """`indep_robot.references` for ``rb``'s radius and gauge (per-side ω references)."""
    return _indep_references(duration, dt, speed, rb=rb)  # type: ignore[arg-type]


def _path(ref: dict[str, np.ndarray], dt: float, rb: MjRobot
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The references' kinematic path (no slip): s, x, y, heading per period."""
    v = rb.radius * (ref["left"] + ref["right"]) / 2
    r = rb.radius * (ref["right"] - ref["left"]) / rb.gauge
    yaw = np.concatenate(([0.0], np.cumsum(r[:-1] * dt)))
    x = np.concatenate(([0.0], np.cumsum(v[:-1] * np.cos(yaw[:-1]) * dt)))
    y = np.concatenate(([0.0], np.cumsum(v[:-1] * np.sin(yaw[:-1]) * dt)))
    s = np.concatenate(([0.0], np.cumsum(np.abs(v[:-1]) * dt)))
    return s, x, y, yaw


def _on_path(s_at: float, path: tuple[np.ndarray, ...]) -> tuple[float, float, float]:
    s, x, y, yaw = path
    s_at = min(s_at, float(s[-1]))
    return (float(np.interp(s_at, s, x)), float(np.interp(s_at, s, y)),
            float(np.interp(s_at, s, yaw)))


def _xml(rb: MjRobot, path: tuple[np.ndarray, ...]) -> str:
    """The MJCF model: ground and obstacles, chassis, wheels, couplings, sensors."""
    r, half = rb.radius, rb.gauge / 2
    wm = rb.wheels * rb.wheel_mass * 2
    chassis_mass = rb.mass - wm
    cl, cw, ch = rb.length / 2 + r * 0.6, max(half - rb.wheel_width, 0.1), 0.06  # half sizes
    z0 = r + 0.04  # chassis centre above ground; wheel axles 0.04 below it
    tc, zeta = rb.solref
    contact = f'solref="{tc} {zeta}" solimp="0.9 0.95 0.002 0.5 2"'
    g: list[str] = []
    if rb.obstacles:
        # wet patches: 3 mm boxes on the plane, aligned with the path at their middle
        for i, (s0, s1) in enumerate((rb.wet_at, rb.wet2_at)):
            x, y, yaw = _on_path((s0 + s1) / 2, path)
            g.append(f'<geom name="wet{i}" type="box" size="{(s1 - s0) / 2 + 0.4} 1.4 0.0015" '
                     f'pos="{x} {y} 0.0015" euler="0 0 {yaw}" friction="{rb.mu_wet}" '
                     f'priority="1" condim="3" {contact} rgba=".3 .4 .8 1"/>')
        # hummock: a sphere of radius 2.5 m buried to leave hummock_h above the ground
        x, y, _ = _on_path(rb.hummock_at, path)
        rs = 2.5
        g.append(f'<geom name="hummock" type="sphere" size="{rs}" '
                 f'pos="{x} {y} {rb.hummock_h - rs}" friction="{rb.mu}" priority="1" '
                 f'condim="3" {contact}/>')
        # ridge: a capsule 0.25 m in radius, 3 m long, across the path
        x, y, yaw = _on_path(rb.ridge_at, path)
        rc = 0.25
        g.append(f'<geom name="ridge" type="capsule" size="{rc} 1.5" '
                 f'pos="{x} {y} {rb.ridge_h - rc}" zaxis="{-math.sin(yaw)} {math.cos(yaw)} 0" '
                 f'friction="{rb.mu}" priority="1" condim="3" {contact}/>')
    w = []
    eq = []
    # road-wheel suspension: a sprung, damped slider per wheel, preloaded to carry its share
    share = rb.mass / (2 * rb.wheels)
    ks = share * 9.81 / rb.susp_sag
    cs = 2 * rb.susp_zeta * math.sqrt(ks * share)
    susp = (f'<joint type="slide" axis="0 0 1" stiffness="{ks}" damping="{cs}" '
            f'springref="{-rb.susp_sag}" range="-0.03 0.03" limited="true"/>')
    xs = np.linspace(rb.length / 2, -rb.length / 2, rb.wheels)
    armature = rb.rotor_inertia * rb.gear ** 2 + rb.gear_inertia + rb.belt_mass * r ** 2
    for s, sy in (("left", half), ("right", -half)):
        for i, xw in enumerate(xs[::-1]):  # i = 0: the rearmost wheel, the sprocket
            arm = f' armature="{armature}"' if i == 0 else ""
            w.append(f'<body name="{s}{i}" pos="{xw} {sy} -0.04">'
                     f'{susp}<joint name="{s}{i}" type="hinge" axis="0 1 0"{arm}/>'
                     f'<geom type="cylinder" size="{r} {rb.wheel_width / 2}" '
                     f'euler="{math.pi / 2} 0 0" '
                     f'mass="{rb.wheel_mass}" contype="2" conaffinity="1" friction="0.3"/>'
                     f'</body>')
            if i:
                eq.append(f'<joint joint1="{s}{i}" joint2="{s}0" polycoef="0 1 0 0 0" '
                          f'solref="{2 * rb.h} 1"/>')
    return f"""<mujoco model="mj_tracked">
  <compiler angle="radian"/>
  <option timestep="{rb.h}" integrator="implicitfast" cone="pyramidal"/>
  <worldbody>
    <geom name="ground" type="plane" size="60 60 0.1" friction="{rb.mu}"
          priority="1" condim="3" {contact}/>
    {"".join(g)}
    <body name="chassis" pos="0 0 {z0 + 0.2 if rb.stand else z0}">
      {"" if rb.stand else '<freejoint name="root"/>'}
      <geom type="box" size="{cl} {cw} {ch}" mass="{chassis_mass}" contype="2" conaffinity="1"/>
      <site name="imu" pos="0 0 0"/>
      {"".join(w)}
    </body>
  </worldbody>
  <equality>{"".join(eq)}</equality>
  <sensor>
    <velocimeter name="vel" site="imu"/>
    <gyro name="gyro" site="imu"/>
    <framepos name="pos" objtype="site" objname="imu"/>
  </sensor>
</mujoco>"""


def build(rb: MjRobot, ref: dict[str, np.ndarray] | None = None, dt: float = 0.01
          ) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The compiled model and its data for ``rb``, the course laid along ``ref``'s path."""
    ref = references(40.0, dt, rb=rb) if ref is None else ref
    m = mujoco.MjModel.from_xml_string(_xml(rb, _path(ref, dt, rb)))
    return m, mujoco.MjData(m)


class _Motors:
    """Both DC motors and the command delay line, stepped with MuJoCo."""

    def __init__(self, rb: MjRobot, model: mujoco.MjModel):
        self.rb = rb
        self.c = [rb.side(s) for s in SIDES]
        self.dof = [int(model.jnt_dofadr[model.joint(f"{s}0").id]) for s in SIDES]
        self.qadr = [int(model.jnt_qposadr[model.joint(f"{s}0").id]) for s in SIDES]
        self.i = [0.0, 0.0]
        self.decay = [math.exp(-rb.h * c["res"] / c["ind"]) for c in self.c]
        self.nd = round(rb.delay / rb.h)


def drive(controller: str, gains: object, ref: dict[str, np.ndarray], *, rb: MjRobot = MjRobot(),
          seed: int = 0, dt: float = 0.01, geometry: bool = True,
          voltage: tuple[float, float] | None = None) -> FieldRun:
    """Drive ``controller`` with ``gains`` on the references and log what the robot's sensors
    see, as a FieldRun (``geometry``: write the robot's geometry into the run's metadata).
    ``voltage``: open loop instead, a constant (left, right) command (the controller unused)."""
    model, data = build(rb, ref, dt)
    g = coerce_gains(controller, gains)
    ctl = {s: make_step(g, dt, rb.u_max) for s in SIDES}
    rng = np.random.default_rng(seed)
    mot = _Motors(rb, model)
    nsub = round(dt / rb.h)
    nd = min(mot.nd, nsub)
    sens = {k: int(model.sensor_adr[model.sensor(k).id]) for k in ("vel", "gyro", "pos")}
    dof, qadr, res_, rcoef = mot.dof, mot.qadr, [c["res"] for c in mot.c], rb.coul_w
    nk = [rb.gear * c["k"] for c in mot.c]
    visc = [c["visc"] for c in mot.c]
    coul = [c["coul"] for c in mot.c]
    decay = mot.decay
    cur = [0.0, 0.0]
    qv, qf, qp, sd = data.qvel, data.qfrc_applied, data.qpos, data.sensordata
    body = model.body("chassis").id
    xf, xmat = data.xfrc_applied[body], data.xmat[body]
    f_rr = rb.c_rr * rb.mass * 9.81
    vadr = sens["vel"]

    def substep(u: tuple[float, float]) -> None:
        for j in (0, 1):
            w = float(qv[dof[j]])
            iss = (u[j] - nk[j] * w) / res_[j]
            cur[j] = iss + (cur[j] - iss) * decay[j]
            qf[dof[j]] = nk[j] * cur[j] - visc[j] * w - coul[j] * math.tanh(w / rcoef)
        f = -f_rr * math.tanh(float(sd[vadr]) / 0.02)  # along the chassis' x axis
        xf[0], xf[1], xf[2] = f * xmat[0], f * xmat[3], f * xmat[6]
        mujoco.mj_step(model, data)

    for _ in range(round(rb.settle / rb.h)):
        substep((0.0, 0.0))
    # the log starts here: position and heading relative to the settled pose
    p0 = sd[sens["pos"]:sens["pos"] + 3].copy()
    q = 2 * math.pi / (rb.cpr * rb.gear)  # sprocket angle per count [rad]
    a0 = [float(qp[qadr[j]]) for j in (0, 1)]
    prev = [0, 0]
    n_steps = ref["left"].size
    dref = {s: np.gradient(ref[s], dt) for s in ref}
    rows = []
    u_prev = (0.0, 0.0)
    for k in range(n_steps):
        meas = {}
        for j, s in enumerate(SIDES):
            c = math.floor((float(qp[qadr[j]]) - a0[j]) / q)
            w_enc = (c - prev[j]) * q / dt if k else 0.0
            prev[j] = c
            meas[s] = w_enc + rb.omega_noise * rng.standard_normal()
        us = {}
        if voltage is None:
            for s in SIDES:
                if k == 0:
                    ctl[s].reset(meas[s] - ref[s][0])
                _, us[s] = ctl[s].step(meas[s], float(ref[s][k]), float(dref[s][k]))
        else:
            us = dict(zip(SIDES, voltage, strict=True))
        vb = float(sd[sens["vel"]])
        yr = float(sd[sens["gyro"] + 2])
        px, py = (sd[sens["pos"]:sens["pos"] + 2] - p0[:2]).tolist()
        rows.append((k * dt, meas["left"], ref["left"][k], us["left"], meas["right"],
                     ref["right"][k], us["right"], vb + rb.v_noise * rng.standard_normal(),
                     yr + rb.gyro_noise * rng.standard_normal(), px, py))
        u = (min(max(us["left"], -rb.u_max), rb.u_max), min(max(us["right"], -rb.u_max),
                                                              rb.u_max))
        if not all(math.isfinite(x) for x in u):
            u = (0.0, 0.0)
        for i in range(nsub):
            substep(u_prev if i < nd else u)
        u_prev = u
    cols = ["t", "left.omega", "left.omega_ref", "left.u", "right.omega", "right.omega_ref",
            "right.u", "v", "yaw_rate", "x", "y"]
    df = pd.DataFrame(rows, columns=cols).set_index("t")
    geo = VehicleGeometry(sprocket_radius=rb.radius, track_gauge=rb.gauge,
                          track_length=rb.length) if geometry else VehicleGeometry()
    meta = RunMeta(source=f"mujoco:{controller}:{seed}", format="simulated", dt=dt, vehicle=geo,
                   import_report=ImportReport(derived=(f"mujoco robot {asdict(rb)}",)))
    return FieldRun.from_frame(df, dt=dt, source=meta.source, meta=meta)
