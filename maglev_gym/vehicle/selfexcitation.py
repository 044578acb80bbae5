"""Vehicle-girder self-excited vibration at standstill: a closed loop that shows it, and its check.

The loop (``InertialFeedback``), per magnet, decentralised, as industrial EMS levitation
controllers are built: the current command

    i*_j = i_op + k_p (delta_j - delta_0) + k_d delta_j' + k_v v_j + k_a a_j,

with v_j and a_j the magnet's inertial (absolute) vertical velocity and acceleration, the
signals of an accelerometer on the magnet (``Vehicle.magnet_velocities_m_s``; the
acceleration from ``Vehicle.derivatives`` at the sample), reaches the coil through a PI current
loop of finite bandwidth (``coil.CurrentLoop``'s gains and anti-windup) driving the coil voltage
through L(z) (``Vehicle.coil_step``). Sampled every ``dt_s``, the voltage held (zero-order
hold), the PI integrator stepped by Euler.

Why it can self-excite: a law of the relative gap alone (spring and damper between frame and
girder) is passive, so it cannot feed a girder mode. The inertial terms are not: they react on
the girder with forces set by the frame's absolute motion, and the slow current loop puts a
phase lag between command and force. On a light, soft span whose mode lies near the loop's own
band the loop then pumps energy into the girder; the mechanism is the one reviewed by Zhou,
Hansen, Li and Chang, Int. J. Acoustics and Vibration 15(1), 2010, 10-23, and suppressed in
Zhou, Hansen and Li, J. Sound and Vibration 330, 2011, 883-901; standstill coupling on light
girders: Kim, Han, Han and Yang, Vehicle System Dynamics 53(4), 2015, 587-601.

ASSUMPTIONS (no gains or girder of those papers are reproduced; maglev-gym's choices):

* ``SELF_EXCITING``: k_p = 5000 A/m, k_d = 0, k_v = 20 A s/m, k_a = 0.3 A s^2/m, a 10 Hz current
  loop. On the rigid guideway it is stable (slowest pole the air spring's, -1.22 1/s);
* ``SOFT_GIRDER``: a light span, mu = 1000 kg/m on 24 m (modal mass 12 t, of the order of the
  one frame's 3.4 t share: a girder lighter than the Shanghai one by 7.9x), EI for a 10 Hz first
  mode; ``STIFF_GIRDER``: the same span with EI x 16 (a 40 Hz first mode).

``sampled_closed_loop`` is the exact one-period map of the linearised sampled loop (the
mechanics and coil of ``Vehicle.linearize_coil``, the hold by ``expm``), ``growth_rates`` its
eigenvalues as s = ln(z) / dt; ``simulate`` runs the nonlinear loop and ``envelope_growth_rate``
measures its growth. ``maglev-bench vehicle self-excitation`` (``write``) writes the figure and the
numbers to ``results/vehicle/``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.linalg import expm

from maglev_gym.common.validate import check_nonnegative, check_positive
from maglev_gym.dynamics.coil import CoilParams, CurrentLoop
from maglev_gym.dynamics.guideway import BeamParams, Guideway
from maglev_gym.dynamics.vehicle import Vehicle, VehicleParams

SOFT_SPAN_KG_M = 1000.0
"""ASSUMPTION: the light span's mass per length [kg/m] (module docstring)."""


def span_for_frequency(first_mode_hz: float, mass_per_length_kg_m: float = SOFT_SPAN_KG_M,
                       span_m: float = 24.0, n_modes: int = 3) -> BeamParams:
    """The span whose first mode is ``first_mode_hz``: EI = mu (w_1 (L / pi)^2)^2."""
    check_positive("first_mode_hz", first_mode_hz, maximum=1e4)
    w = 2.0 * math.pi * first_mode_hz
    ei = mass_per_length_kg_m * (w * (span_m / math.pi) ** 2) ** 2
    return BeamParams(span_m=span_m, bending_stiffness_n_m2=ei,
                      mass_per_length_kg_m=mass_per_length_kg_m, n_modes=n_modes)


SOFT_GIRDER = span_for_frequency(10.0)
"""ASSUMPTION: a light, soft 24 m span (1000 kg/m, first mode 10 Hz)."""
STIFF_GIRDER = span_for_frequency(40.0)
"""The same span made stiff: EI x 16, first mode 40 Hz."""


@dataclass(frozen=True)
class InertialFeedback:
    """The decentralised law of the module docstring, the same gains on every magnet.

    Attributes:
        gap_gain_a_m: k_p [A/m].
        gap_rate_gain_a_s_m: k_d [A s/m].
        velocity_gain_a_s_m: k_v on the magnet's inertial velocity [A s/m].
        acceleration_gain_a_s2_m: k_a on its inertial acceleration [A s^2/m].
        current_loop_hz: the PI current loop's bandwidth (``coil.CurrentLoop``) [Hz].
        voltage_max_v: the chopper's limit (``coil.CoilParams``) [V].
    """

    gap_gain_a_m: float = 5000.0
    gap_rate_gain_a_s_m: float = 0.0
    velocity_gain_a_s_m: float = 20.0
    acceleration_gain_a_s2_m: float = 0.3
    current_loop_hz: float = 10.0
    voltage_max_v: float = 440.0

    def __post_init__(self) -> None:
        for name in ("gap_gain_a_m", "gap_rate_gain_a_s_m", "velocity_gain_a_s_m",
                     "acceleration_gain_a_s2_m"):
            check_nonnegative(f"InertialFeedback.{name}", getattr(self, name), maximum=1e9)
        CurrentLoop(self.current_loop_hz)
        CoilParams(self.voltage_max_v)

    def gains(self) -> np.ndarray:
        """(k_p, k_d, k_v, k_a)."""
        return np.array([self.gap_gain_a_m, self.gap_rate_gain_a_s_m, self.velocity_gain_a_s_m,
                         self.acceleration_gain_a_s2_m])


SELF_EXCITING = InertialFeedback()
"""ASSUMPTION: the gains that self-excite ``SOFT_GIRDER`` and not ``STIFF_GIRDER``."""


def vehicle_on(beam: BeamParams | None, n_magnets: int = 2) -> Vehicle:
    """The default frame (``VehicleParams.for_magnets``) standing on ``beam`` (None: rigid)."""
    return Vehicle(VehicleParams.for_magnets(n_magnets), Guideway(beam))


def sampled_closed_loop(vehicle: Vehicle, law: InertialFeedback, dt_s: float = 1e-3
                        ) -> np.ndarray:
    """The one-period map of the linearised sampled loop, on (positions, velocities, currents,
    PI integrators) as deviations: the plant ``Vehicle.linearize_coil`` under a held voltage
    (exact by ``expm``), the law and the PI loop as ``simulate`` runs them."""
    check_positive("dt_s", dt_s, maximum=1.0)
    a, b = vehicle.linearize_coil()
    p, n = vehicle.params, vehicle.n_dof
    k, nx = p.n_magnets, a.shape[0]
    kp_v, ki_v = CurrentLoop(law.current_loop_hz).gains(p.magnet)
    block = np.zeros((nx + k, nx + k))
    block[:nx, :nx], block[:nx, nx:] = a * dt_s, b * dt_s
    hold = expm(block)
    phi, gamma = hold[:nx, :nx], hold[:nx, nx:]
    d, layout = vehicle.gap_matrix(), np.zeros((k, n))
    layout[:, :p.n_frame_dofs] = p.layout
    kp, kd, kv, ka = law.gains()
    command = np.hstack([kp * d, kd * d + kv * layout, np.zeros((k, k))]) \
        + ka * layout @ a[n:2 * n]  # i* - i_op, the acceleration as the accelerometer reads it
    error = command - np.hstack([np.zeros((k, 2 * n)), np.eye(k)])  # i* - i
    out = np.zeros((nx + k, nx + k))
    out[:nx, :nx] = phi + gamma @ (kp_v * error)
    out[:nx, nx:] = gamma
    out[nx:, :nx] = dt_s * ki_v * error
    out[nx:, nx:] = np.eye(k)
    return out


def growth_rates(vehicle: Vehicle, law: InertialFeedback, dt_s: float = 1e-3) -> np.ndarray:
    """The sampled loop's eigenvalues as continuous rates s = ln(z) / dt [1/s, rad/s], the
    fastest-growing first."""
    z = np.linalg.eigvals(sampled_closed_loop(vehicle, law, dt_s)).astype(complex)
    s = np.log(z) / dt_s
    return s[np.argsort(-s.real, kind="stable")]


def simulate(vehicle: Vehicle, law: InertialFeedback, duration_s: float, dt_s: float = 1e-3,
             kick_m: float = 1e-7, substeps: int = 1) -> dict[str, np.ndarray]:
    """The nonlinear loop from the balanced state with the first girder mode (rigid: the frame's
    heave) displaced by ``kick_m``, no load: the times, each magnet's gap and current, the
    first modal coordinate (each (T,) or (T, K)) [s, m, A, m]."""
    check_positive("duration_s", duration_s, maximum=1e4)
    check_positive("dt_s", dt_s, maximum=1.0)
    p = vehicle.params
    m, k = p.magnet, p.n_magnets
    kp_v, ki_v = CurrentLoop(law.current_loop_hz).gains(m)
    kp, kd, kv, ka = law.gains()
    i_op = p.balance_current_a
    r_i_op, vmax = m.coil_resistance_ohm * i_op, law.voltage_max_v
    positions, velocities = vehicle.balanced_state()
    positions[vehicle.body_index + 1 if vehicle.guideway.n_states else 0] += kick_m
    state = (positions, velocities)
    current, integrator = np.full(k, i_op), np.full(k, r_i_op)
    loads = [np.zeros(k + 1)] * (2 * substeps + 1)
    steps = int(round(duration_s / dt_s))
    out = {"time_s": np.arange(steps + 1) * dt_s, "gap_m": np.empty((steps + 1, k)),
           "current_a": np.empty((steps + 1, k)), "mode_m": np.zeros(steps + 1)}
    modes = vehicle.body_index + 1
    for step in range(steps + 1):
        gap, rate = vehicle.gaps_and_rates(state, 0.0)
        out["gap_m"][step], out["current_a"][step] = gap, current
        if vehicle.guideway.n_states:
            out["mode_m"][step] = state[0][modes]
        if step == steps:
            break
        accel = vehicle.derivatives(state, current, loads[0], 0.0)[1][:p.n_frame_dofs]
        command = i_op + kp * (gap - m.nominal_gap_m) + kd * rate \
            + kv * vehicle.magnet_velocities_m_s(state) + ka * (p.layout @ accel)
        error = command - current
        raw = kp_v * error + integrator
        voltage = np.clip(raw, -vmax, vmax)
        integrator = np.where(raw == voltage, integrator + dt_s * ki_v * error, integrator)
        state, current = vehicle.coil_step(state, current, voltage, loads, 0.0, dt_s)
    return out


def envelope(time_s: np.ndarray, signal: np.ndarray, start_s: float, stop_s: float
             ) -> tuple[float, float]:
    """(growth rate [1/s], frequency [Hz]) of ``signal`` in [start_s, stop_s], its mean
    removed: the least-squares slope of ln |signal| through its local peaks, and the count of
    its upward zero crossings over their time span."""
    window = (time_s >= start_s) & (time_s <= stop_s)
    t, x = time_s[window], signal[window] - np.mean(signal[window])
    y = np.abs(x)
    peaks = np.flatnonzero((y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:])) + 1
    up = np.flatnonzero((x[:-1] < 0.0) & (x[1:] >= 0.0))
    if len(peaks) < 4 or len(up) < 2:
        raise ValueError(f"envelope needs 4 peaks and 2 upward zero crossings in [{start_s}, "
                         f"{stop_s}] s, found {len(peaks)} and {len(up)}")
    rate = float(np.polyfit(t[peaks], np.log(y[peaks]), 1)[0])
    return rate, float((len(up) - 1) / (t[up[-1]] - t[up[0]]))


GAP_GAINS_A_M: tuple[float, ...] = (3000.0, 3500.0, 4000.0, 4500.0, 5000.0)
"""The gap gains k_p of ``check``'s sweep (the other gains ``SELF_EXCITING``'s) [A/m]."""
CURRENT_LOOPS_HZ: tuple[float, ...] = (5.0, 10.0, 20.0, 40.0)
"""The current-loop bandwidths of ``check``'s second sweep [Hz]."""


def check(duration_s: float = 5.0, law: InertialFeedback = SELF_EXCITING) -> dict[str, Any]:
    """The eigenvalues (``growth_rates``) and the nonlinear growth (``simulate``, ``envelope``
    of the front gap over the run's second half) of ``law`` on the rigid guideway,
    ``SOFT_GIRDER`` and ``STIFF_GIRDER``, and the fastest rate of each over the sweeps of the
    gap gain and the current loop; ``"soft_fast_loop"``: the soft girder under the law with a
    20 Hz current loop (the suppression); the runs themselves under ``"runs"``."""
    rows: dict[str, Any] = {"runs": {}}
    vehicles = {"rigid": vehicle_on(None), "soft": vehicle_on(SOFT_GIRDER),
                "stiff": vehicle_on(STIFF_GIRDER)}
    cases = [(name, vehicle, law) for name, vehicle in vehicles.items()]
    cases.append(("soft_fast_loop", vehicles["soft"], replace(law, current_loop_hz=20.0)))
    for name, vehicle, case_law in cases:
        beam = vehicle.guideway.beam
        s = growth_rates(vehicle, case_law)
        run = simulate(vehicle, case_law, duration_s)
        rate, hz = envelope(run["time_s"], run["gap_m"][:, 0], 0.5 * duration_s, duration_s)
        rows[name] = {
            "first_mode_hz": None if beam is None else float(beam.omega_rad_s[0] / (2 * math.pi)),
            "fastest_rate_1_s": float(s[0].real),
            "fastest_frequency_hz": abs(float(s[0].imag)) / (2 * math.pi),
            "nonlinear_growth_1_s": rate, "nonlinear_frequency_hz": hz,
            "final_gap_error_m": float(np.max(np.abs(run["gap_m"][-200:, 0]
                                                     - vehicle.params.magnet.nominal_gap_m)))}
        rows["runs"][name] = run
    rows["gap_gain_sweep"] = [
        {"gap_gain_a_m": kp, **{f"{name}_fastest_rate_1_s": float(growth_rates(
            vehicle, replace(law, gap_gain_a_m=kp))[0].real) for name, vehicle in vehicles.items()}}
        for kp in GAP_GAINS_A_M]
    rows["current_loop_sweep"] = [
        {"current_loop_hz": hz, **{f"{name}_fastest_rate_1_s": float(growth_rates(
            vehicle, replace(law, current_loop_hz=hz))[0].real) for name, vehicle in vehicles.items()}}
        for hz in CURRENT_LOOPS_HZ]
    return rows


def figure(rows: dict[str, Any], path: Path) -> None:
    """A PNG of the front magnet's gap error on the soft girder, the stiff one and the soft one
    under a faster current loop (``check``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.6))
    nominal_m = VehicleParams().magnet.nominal_gap_m
    for name, colour, label in (("soft", "tab:red", "soft girder, 10 Hz current loop"),
                                ("stiff", "tab:blue", "stiff girder, 10 Hz current loop"),
                                ("soft_fast_loop", "tab:green", "soft girder, 20 Hz current loop")):
        run, row = rows["runs"][name], rows[name]
        ax.plot(run["time_s"], 1e6 * (run["gap_m"][:, 0] - nominal_m), color=colour, lw=0.7,
                label=f"{label} ({row['first_mode_hz']:.0f} Hz span): max Re s = "
                f"{row['fastest_rate_1_s']:+.2f} 1/s")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("front gap error [µm]")
    ax.set_yscale("symlog", linthresh=0.1)
    ax.set_title("Standstill self-excitation of a soft girder, and its suppression")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write(out: str | Path, duration_s: float = 5.0) -> dict[str, Any]:
    """Write ``self_excitation.png`` and ``self_excitation.json`` (``check`` over
    ``duration_s``) to ``out``; the numbers."""
    from maglev_gym.common.files import atomic_write_json

    rows = check(duration_s)
    out = Path(out)
    figure(rows, out / "self_excitation.png")
    numbers = {k: v for k, v in rows.items() if k != "runs"}
    atomic_write_json(out / "self_excitation.json", numbers)
    return numbers
