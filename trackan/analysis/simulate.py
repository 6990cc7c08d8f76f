"""Synthetic runs for samples and tests.

`simulate_field_run` drives the skid-steer vehicle of `trackan.model.vehicle` along an L- or
U-shaped path on a soil of `trackan.model.terrain`, steered by pure pursuit, each track's drive
closed-loop under a chosen controller (the paper's field tests, §4), and logs what a TR400 would:
per side ω, ω_ref, u, current; x, y, v, yaw_rate, sinkage — with the sensor noise and
quantisation of `SensorModel`.

`drive_bench_run` makes a drive-bench run: both tracks follow a reference profile of steps,
ramps and sinusoids under a known load, closed-loop with a chosen ("logged") controller on a
known plant, through the same replay kernels as `trackan.replay`. The logged ω is the plant's
ω plus the measurement noise the controller saw; ``u`` is the command it applied. Every input is
stated in the returned run's import report, so a user can check identification and replay
against the truth.

``python tools/make_samples.py`` regenerates the bundled samples byte for byte (`make_samples`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from trackan.control import CONTROLLERS, make_step
from trackan.control._gains import gains_from_mapping
from trackan.control.aitsm import BENCH_GAINS
from trackan.engine import replay
from trackan.errors import SimulationError
from trackan.io.write import write_run
from trackan.model.drive import DriveParams
from trackan.model.terrain import SoilParams
from trackan.model.terrain import soil as terrain_soil
from trackan.model.vehicle import (
    PurePursuit,
    VehicleParams,
    VehicleState,
    path_l,
    path_u,
    static_sinkage,
    track_forces,
    vehicle_step,
)
from trackan.run import SIDES, FieldRun, ImportReport, LoggedController, RunMeta

__all__ = [
    "BENCH_GAINS",
    "BENCH_PLANT",
    "SensorModel",
    "SoilPatches",
    "bench_load",
    "bench_noise",
    "drive_bench_run",
    "reference_profile",
    "simulate_field_run",
    "wave_reference",
]

#: The bench sample's plant: deliberately off nominal, so identification has something to find.
BENCH_PLANT: Mapping[str, DriveParams] = {
    "left": DriveParams(0.050, 0.95),
    "right": DriveParams(0.047, 1.00),
}

# (start [s], kind, parameters) over one 60 s period; kinds: hold v | ramp v0 v1 | sine c a f
_MIXED: tuple[tuple[float, str, tuple[float, ...]], ...] = (
    (0.0, "ramp", (0.0, 3.0)),
    (8.0, "hold", (3.0,)),
    (14.0, "hold", (4.0,)),  # step +1 rad/s
    (20.0, "sine", (4.0, 1.5, 0.25)),
    (32.0, "ramp", (4.0, 6.0)),
    (40.0, "hold", (6.0,)),
    (46.0, "sine", (5.0, 1.0, 0.5)),  # step −1 rad/s, then a sine
    (54.0, "ramp", (5.0, 0.0)),
)
_PERIOD = 60.0


def reference_profile(t: np.ndarray, side: str = "left") -> np.ndarray:
    """Wheel-speed reference [rad/s] of steps, ramps and sinusoids within [0, 6] rad/s.

    One 60 s period (repeated): ramp 0→3, hold 3, step to 4, sine 4 ± 1.5 at 0.25 Hz, ramp 4→6,
    hold 6, step to a sine 5 ± 1 at 0.5 Hz, ramp 5→0. The right side runs the same profile
    scaled by 0.85 plus a slow 0.3 rad/s sine (a gentle turn), clipped to [0, 6].
    """
    t = np.asarray(t, dtype=np.float64)
    ph = np.mod(t, _PERIOD)
    out = np.zeros_like(ph)
    starts = [s for s, _, _ in _MIXED] + [_PERIOD]
    for (t0, kind, p), t1 in zip(_MIXED, starts[1:], strict=True):
        m = (ph >= t0) & (ph < t1)
        x = ph[m] - t0
        if kind == "hold":
            out[m] = p[0]
        elif kind == "ramp":
            out[m] = p[0] + (p[1] - p[0]) * x / (t1 - t0)
        else:
            out[m] = p[0] + p[1] * np.sin(2 * np.pi * p[2] * x)
    if side == "right":
        out = np.clip(0.85 * out + 0.3 * np.sin(2 * np.pi * t / 40.0), 0.0, 6.0)
    return np.asarray(out)


def bench_load(t: np.ndarray, side: str = "left") -> np.ndarray:
    """The bench load d [V]: 0.3 + 0.2·sin(t) on the left, 0.25 + 0.2·sin(1.3·t + 1) right."""
    t = np.asarray(t, dtype=np.float64)
    if side == "left":
        return np.asarray(0.3 + 0.2 * np.sin(t))
    return np.asarray(0.25 + 0.2 * np.sin(1.3 * t + 1.0))


def bench_noise(n: int, noise: float, seed: int, sides: Sequence[str] = SIDES
                ) -> dict[str, np.ndarray]:
    """The speed-sensor noise [rad/s] `drive_bench_run` adds (and its controller saw)."""
    rng = np.random.default_rng(seed)
    return {s: noise * rng.standard_normal(n) for s in sides}


def drive_bench_run(
    duration: float = 60.0,
    dt: float = 0.01,
    *,
    controller: str = "aitsm",
    gains: Any = None,
    plant: DriveParams | Mapping[str, DriveParams] | None = None,
    load: Mapping[str, np.ndarray] | None = None,
    noise: float = 0.005,
    seed: int = 0,
    u_max: float = 24.0,
    sides: Sequence[str] = SIDES,
    reference: Mapping[str, np.ndarray] | None = None,
) -> FieldRun:
    """A closed-loop drive-bench run (see the module docstring).

    Args:
        duration: run length [s]; dt: control period [s].
        controller: the logged controller (``"aitsm"``, ``"smc"``, ``"pid"``).
        gains: its gains (default `BENCH_GAINS` for AITSM, Table 1 otherwise).
        plant: the true plant, one for both sides or per side (default `BENCH_PLANT`).
        load: side → load [V] per sample (default `bench_load`).
        noise: speed-sensor noise σ [rad/s], Gaussian, seeded.
        seed: noise seed.
        reference: side → wheel-speed reference [rad/s] per sample (default
            `reference_profile`).
    """

    n = round(duration / dt)
    t = np.arange(n) * dt
    refs = ({s: np.asarray(reference[s], dtype=np.float64) for s in sides}
            if reference is not None else {s: reference_profile(t, s) for s in sides})
    frame = pd.DataFrame({f"{s}.omega_ref": refs[s] for s in sides}, index=pd.Index(t, name="t"))
    base = FieldRun.from_frame(frame, dt=dt, source="simulate")
    plant = plant if plant is not None else BENCH_PLANT
    loads = dict(load) if load is not None else {s: bench_load(t, s) for s in sides}
    nz = bench_noise(n, noise, seed, sides)
    if gains is None and controller in CONTROLLERS:
        gains = CONTROLLERS[controller].bench_gains
    res = replay(base, controllers=(controller,), gains={controller: gains} if gains else None,
                 plant=plant, disturbance=loads, u_max=u_max, noise=nz, sides=list(sides))
    cols: dict[str, np.ndarray] = {}
    for s in sides:
        tr = res.trace(controller, s)
        if len(tr) != n:
            raise SimulationError(f"the logged {controller} diverged on the {s} side at "
                               f"t = {tr.index[-1]:.3g} s; choose other gains")
        cols[f"{s}.omega"] = tr["omega"].to_numpy() + nz[s]
        cols[f"{s}.omega_ref"] = refs[s]
        cols[f"{s}.u"] = tr["u"].to_numpy()
    df = pd.DataFrame(cols, index=pd.Index(t, name="t"))
    plants = res.plant
    g = res.gains[controller]
    report = ImportReport(
        derived=(
            f"simulated drive bench: logged controller {controller} with gains {g.to_dict()}",
            *(f"{s}: true plant m = {plants[s].m:g}, n = {plants[s].n:g}" for s in sides),
            "load: " + ("given" if load is not None
                        else "bench_load (see trackan.analysis.simulate)"),
            f"speed noise σ = {noise:g} rad/s (seed {seed}); u limit {u_max:g} V",
        ),
    )
    meta = RunMeta(source="simulate:drive_bench", format="simulated", dt=dt,
                   import_report=report,
                   logged_controller=LoggedController.of(controller, g.to_dict(), "simulate"))
    return FieldRun.from_frame(df, dt=dt, source="simulate:drive_bench", meta=meta)


@dataclass(frozen=True, slots=True)
class SensorModel:
    """Sensor noise (Gaussian σ) and quantisation of a simulated field run.

    Attributes:
        omega: wheel-speed noise [rad/s]. omega_counts: encoder counts per drive-wheel turn
            (4096-count motor encoder behind a 30:1 gear): the noisy speed is sampled and
            rounded to the lattice 2π/(counts·dt) a per-period count difference lies on. It is
            not the mean over the period that a count difference is (no half-period delay;
            `benchmarks/indep_robot.py` has that sensor).
        current: [A]. v: ground speed [m/s]. xy: position (RTK GNSS) [m].
        yaw_rate: [rad/s]. sinkage: [m].
    """

    omega: float = 0.005
    omega_counts: int = 4096 * 30
    current: float = 0.05
    v: float = 0.02
    xy: float = 0.02
    yaw_rate: float = 0.002
    sinkage: float = 0.0005

    @classmethod
    def none(cls) -> SensorModel:
        """Perfect sensors (no noise, no quantisation)."""
        return cls(0.0, 0, 0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class SoilPatches:
    """Soil that changes along the way: patch i (of ``length`` metres, by distance travelled,
    cycling) scales the soil's thrust limit F_max = A·c + W·tanφ by ``fmax[i]`` (through c and
    tanφ) and its shear modulus K by ``k[i]``."""

    length: float = 3.0
    fmax: tuple[float, ...] = (1.0, 0.7, 1.25, 0.85, 1.15, 0.75)
    k: tuple[float, ...] = (1.0, 1.6, 0.7, 1.3, 0.8, 1.2)

    def __post_init__(self) -> None:
        if not (self.length > 0 and self.fmax and len(self.fmax) == len(self.k)
                and all(x > 0 for x in (*self.fmax, *self.k))):
            raise SimulationError("SoilPatches: a length > 0 and equal-length positive scales")

    def soil_at(self, base: SoilParams, distance: float) -> SoilParams:
        """The soil under the vehicle after ``distance`` metres."""
        i = int(distance // self.length) % len(self.fmax)
        f = self.fmax[i]
        return base.with_(c=base.c * f, phi=math.atan(math.tan(base.phi) * f), K=base.K * self.k[i])


def wave_reference(duration: float = 60.0, dt: float = 0.01, *, speed: float = 0.6,
                   sprocket_radius: float = 0.12, track_gauge: float = 0.55
                   ) -> dict[str, np.ndarray]:
    """Fixed per-side wheel-speed references [rad/s]: straights, turns and speed waves.

    Every 20 s: a ramp up to ``speed`` (4 s), a straight with a slow speed wave (±25 %, 0.2 Hz),
    a left turn of 1.5 m radius (4 s, stepped into), a faster wave (±15 %, 0.7 Hz), a right
    turn of 2.5 m radius, then a ramp down to a short stop.
    """
    t = np.arange(round(duration / dt)) * dt
    ph = np.mod(t, 20.0)
    v = np.where(ph < 4.0, speed * ph / 4.0, speed)
    v = np.where((ph >= 4.0) & (ph < 8.0),
                 speed * (1 + 0.25 * np.sin(2 * np.pi * 0.2 * (ph - 4))), v)
    v = np.where((ph >= 12.0) & (ph < 15.0),
                 speed * (1 + 0.15 * np.sin(2 * np.pi * 0.7 * (ph - 12))), v)
    v = np.where(ph >= 17.0, speed * np.clip((19.0 - ph) / 2.0, 0.0, 1.0), v)
    kappa = np.where((ph >= 8.0) & (ph < 12.0), 1 / 1.5, 0.0)
    kappa = np.where((ph >= 15.0) & (ph < 17.0), -1 / 2.5, kappa)
    half = track_gauge / 2
    return {"left": v * (1 - kappa * half) / sprocket_radius,
            "right": v * (1 + kappa * half) / sprocket_radius}


#: Armature model for the logged current: i = (u − k_w·ω)/R [A] (TR400-like assumption).
ARMATURE_R = 0.5
BACK_EMF = 0.9


def simulate_field_run(
    path: str = "L",
    soil: str | SoilParams = "sandy-loam",
    controller: str = "aitsm",
    gains: Any = None,
    noise: SensorModel | None = None,
    seed: int = 0,
    duration: float | None = None,
    *,
    dt: float = 0.01,
    plant: DriveParams | Mapping[str, DriveParams] | None = None,
    vehicle: VehicleParams | None = None,
    follower: PurePursuit | None = None,
    u_max: float = 24.0,
    max_duration: float = 300.0,
    substeps: int = 10,
    reference: Mapping[str, np.ndarray] | None = None,
    motor_lag: float = 0.0,
    patches: SoilPatches | None = None,
) -> FieldRun:
    """A closed-loop field run at 1/dt Hz (module docstring), deterministic for a seed.

    Args:
        path: ``"L"`` or ``"U"`` (`trackan.model.vehicle.path_l` / `path_u`).
        soil: a preset name of `SOIL_PRESETS` or SoilParams.
        controller: ``"aitsm"`` (default gains `BENCH_GAINS`), ``"smc"`` or ``"pid"`` (Table 1).
        gains: the controller's gains.
        noise: the sensor model (default `SensorModel()`; `SensorModel.none()` for none).
        seed: noise seed.
        duration: run exactly this long [s] (default: until the path end is reached, at most
            ``max_duration``).
        plant: drive plant, one or per side (default nominal, as on the TR400).
        substeps: integration substeps per control period for the drives, terrain and vehicle
            (the command is held over the period). The terrain load is stiff near standstill —
            ∂d/∂ω reaches several V per rad/s against the drive's n ≈ 1 — so one explicit step
            per 10 ms period would be unstable; 10 substeps of 1 ms are not.
        reference: side → wheel-speed reference [rad/s] per period, fixed in advance (e.g.
            `wave_reference`, or the references logged in another run: the same references
            driven by another controller); ``path`` and the follower are then not used. The
            controllers get dω_d/dt as the central difference of the reference (known in
            advance, as in the replay); under pure pursuit, as the backward difference.
        motor_lag: first-order lag [s] between the commanded voltage and the armature's (the
            motor's electrical time constant, L/R); 0 for none.
        patches: soil that changes along the way (`SoilPatches`), by distance travelled.
    """
    if controller not in CONTROLLERS:
        raise SimulationError(f"unknown controller {controller!r}; choose from {list(CONTROLLERS)}")
    if reference is None and path not in ("L", "U"):
        raise SimulationError(f"path must be 'L' or 'U', got {path!r}")
    if not (math.isfinite(motor_lag) and motor_lag >= 0):
        raise SimulationError(f"motor_lag must be finite and >= 0, got {motor_lag!r}")
    fixed: dict[str, np.ndarray] | None = None
    fixed_d: dict[str, np.ndarray] | None = None
    if reference is not None:
        fixed = {sd: np.asarray(reference[sd], dtype=np.float64) for sd in SIDES}
        if len({a.size for a in fixed.values()}) != 1 or fixed["left"].size < 2:
            raise SimulationError("reference needs equal-length arrays of >= 2 samples per side")
        fixed_d = {sd: np.gradient(a, dt) for sd, a in fixed.items()}
        duration = fixed["left"].size * dt
    sp = terrain_soil(soil)
    vp = vehicle or VehicleParams()
    sensors = noise if noise is not None else SensorModel()
    if gains is None:
        g = CONTROLLERS[controller].bench_gains or CONTROLLERS[controller].gains()
    elif isinstance(gains, Mapping):

        g = gains_from_mapping(CONTROLLERS[controller].gains, gains)
    else:
        g = gains
    plants = {sd: plant for sd in SIDES} if isinstance(plant, DriveParams) else (
        dict(plant) if plant is not None else {sd: DriveParams.nominal() for sd in SIDES})
    if substeps < 1:
        raise SimulationError(f"substeps must be >= 1, got {substeps}")
    h = dt / substeps
    zoh = {sd: plants[sd].zoh(h) for sd in SIDES}
    pp = follower or PurePursuit(path_l() if path == "L" else path_u() if path == "U" else
                                 path_l())
    lag = -math.expm1(-h / motor_lag) if motor_lag > 0 else 1.0
    rng = np.random.default_rng(seed)
    ctl = {sd: make_step(g, dt, u_max) for sd in SIDES}
    st = VehicleState()
    w = {"left": 0.0, "right": 0.0}
    ue = {"left": 0.0, "right": 0.0}  # the armature voltage behind the motor lag
    dist = 0.0  # distance travelled [m], for the soil patches
    prev_ref = {"left": 0.0, "right": 0.0}
    half = vp.track_gauge / 2
    q = 2 * math.pi / (sensors.omega_counts * dt) if sensors.omega_counts else 0.0
    z0 = static_sinkage(vp, sp)
    n_max = round((duration if duration is not None else max_duration) / dt)
    rows: list[tuple[float, ...]] = []
    for k in range(n_max):
        t = k * dt
        if fixed is not None:
            refs = {sd: float(fixed[sd][k]) for sd in SIDES}
        else:
            v_cmd, kappa, done = pp.command(st, t)
            if duration is None and done:
                break
            refs = {"left": v_cmd * (1 - kappa * half) / vp.sprocket_radius,
                    "right": v_cmd * (1 + kappa * half) / vp.sprocket_radius}
        row: list[float] = [t]
        u_held: dict[str, float] = {}
        for sd in SIDES:
            meas = w[sd] + sensors.omega * rng.standard_normal()
            if q:
                meas = round(meas / q) * q
            if fixed_d is not None:
                dref = float(fixed_d[sd][k])
            else:
                dref = 0.0 if k == 0 else (refs[sd] - prev_ref[sd]) / dt
            if k == 0:
                ctl[sd].reset(meas - refs[sd])
            _, u = ctl[sd].step(meas, refs[sd], dref)
            cur = (u - BACK_EMF * w[sd]) / ARMATURE_R + sensors.current * rng.standard_normal()
            row += [meas, refs[sd], u, cur]
            u_held[sd] = u
            prev_ref[sd] = refs[sd]
        row += [st.x + sensors.xy * rng.standard_normal(),
                st.y + sensors.xy * rng.standard_normal(),
                st.v + sensors.v * rng.standard_normal(),
                st.r + sensors.yaw_rate * rng.standard_normal(),
                z0 + sensors.sinkage * rng.standard_normal()]
        rows.append(tuple(row))
        # the command is held over the period; drive, terrain and vehicle run on substeps
        for _ in range(substeps):
            here = sp if patches is None else patches.soil_at(sp, dist)
            f_l, f_r, _, _ = track_forces(st, w["left"], w["right"], vp, here)
            for sd, f in (("left", f_l), ("right", f_r)):
                a, b = zoh[sd]
                ue[sd] = u_held[sd] if motor_lag == 0 else ue[sd] + lag * (u_held[sd] - ue[sd])
                w[sd] = a * w[sd] + b * (ue[sd] - vp.load_gain * f)
            st = vehicle_step(st, f_l, f_r, vp, here, h)
            dist += abs(st.v) * h
    cols = ["t"] + [f"{sd}.{c}" for sd in SIDES for c in ("omega", "omega_ref", "u", "current")]
    cols += ["x", "y", "v", "yaw_rate", "sinkage"]
    df = pd.DataFrame(rows, columns=cols).set_index("t")
    how = "fixed-reference" if fixed is not None else f"{path}-path"
    extra = []
    if patches is not None:
        extra.append(f"soil patches every {patches.length:g} m: F_max × {patches.fmax}, "
                     f"K × {patches.k}")
    if motor_lag > 0:
        extra.append(f"motor electrical lag {motor_lag * 1e3:g} ms")
    report = ImportReport(derived=(
        f"simulated {how} field run on {sp.name} (n={sp.n:g}, kc={sp.kc:g}, "
        f"kphi={sp.kphi:g}, c={sp.c:g} Pa, phi={math.degrees(sp.phi):.3g} deg, K={sp.K:g} m)",
        *extra,
        f"controller {controller} with gains {g.to_dict()}",
        *(f"{sd}: true plant m = {plants[sd].m:g}, n = {plants[sd].n:g}" for sd in SIDES),
        f"vehicle {vp}",
        f"sensors {sensors}; seed {seed}",
    ))
    geo = vp.geometry
    src = f"simulate:{path if fixed is None else 'fixed-reference'}:{sp.name}:{controller}"
    meta = RunMeta(source=src, format="simulated", dt=dt, vehicle=geo, import_report=report,
                   logged_controller=LoggedController.of(controller, g.to_dict(), "simulate"))
    return FieldRun.from_frame(df, dt=dt, source=meta.source, meta=meta)


#: The bundled field runs: (path, soil) pairs; paths at sample scale (see `sample_follower`).
SAMPLE_RUNS = (("L", "sandy-loam"), ("L", "dry-sand"), ("U", "sandy-loam"), ("U", "dry-sand"))
#: Formats each bundled field run is written in, with file-name suffixes.
SAMPLE_FORMATS = (("mcap", ".mcap"), ("bag", ".bag"), ("ros2", "_ros2"), ("tlog", ".tlog"),
                  ("bin", ".bin"), ("parquet", ".parquet"))


def sample_follower(path: str) -> PurePursuit:
    """The bundled runs' paths: L of 8 m + 6 m straights, U of 6 m lanes 5 m apart, radius
    2.5 m, at 0.8 m/s (shorter than the defaults to keep the samples small)."""
    pts = path_l(8.0, 6.0, 2.5) if path == "L" else path_u(6.0, 2.5)
    return PurePursuit(pts, lookahead=1.0, speed=0.8)


def make_samples(out_dir: Path) -> list[Path]:
    """Write the bundled samples into ``out_dir`` (deterministic, byte for byte)."""

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    run = drive_bench_run(60.0, 0.01, seed=0)
    written.append(run.to_parquet(out_dir / "bench_mixed_aitsm.parquet"))
    for i, (path, soil_name) in enumerate(SAMPLE_RUNS):
        fr = simulate_field_run(path, soil_name, seed=10 + i, follower=sample_follower(path))
        stem = f"field_{path}_{soil_name.replace('-', '_')}_aitsm"
        for fmt, suffix in SAMPLE_FORMATS:
            written.append(write_run(fr, out_dir / f"{stem}{suffix}", fmt, compress=True))
    return written
