"""The Co-DMP knee reference for the exoskeleton: a fitted DMP coupled to the measured torque.

The dyad model ``exo-codmp fit`` writes (``model.json``) holds, per pair, a periodic DMP for
each participant (in degrees, paper Eqs. 2-7) and the phase-indexed ILC feedforward of the
coupling (Eqs. 15-17). On the exoskeleton the controller plays one participant's DMP and the
wearer is the partner; the coupling is driven by the MEASURED interaction torque:

``F = tau_int / lever_arm_m``  (N; Eq. 17's force)
    ``tau_int`` is the cuff sensor's torque in the bench's convention (positive: the
    exoskeleton pushes the wearer's knee into flexion; ``interaction_sign`` flips a sensor
    mounted the other way) and ``lever_arm_m`` the distance from the knee axis to the cuff
    (configuration). The dyad learned its coupling on a cable force in N; a torque about the
    knee maps to the equivalent force at the cuff through the lever arm.
``e_k = -F_k``  (Eq. 17), clipped to ``+-e_max_n`` and passed through a spike gate;
``C_k = c e_k + F_c,k(phase)``  (Eq. 15, ``PhaseILC.coupling``);
``F_c,k+1 = Q (F_c,k + L e_k)``  (Eq. 16, ``PhaseILC.end_cycle`` at every heel strike);
``tau y' = z + c1 C``, ``tau z' = alpha (beta (g - y) - z) + f(phi) + c2 C_dot``  (Eqs. 11-14).

So when the exoskeleton pushes the knee into flexion (it leads the wearer), ``C < 0`` and the
reference yields towards extension, and the ILC learns, per phase bin, the offset that removes
that push in the next cycles: the interaction torque falls from cycle to cycle.

Gait phase: the heel force of the foot sensor feeds the signals layer's streaming
heel-strike detector (:class:`StrideMeanClock`, a :class:`~exo_codmp.signals.gait_phase.GaitClock`
whose stride estimate is the MEAN OF THE LAST ``stride_window`` STRIDES, default 2). Between
heel strikes the phase comes from the thigh IMU
(:class:`~exo_codmp.signals.gait_phase.ThighPhaseEstimator`: the thigh angle against its
integral, with a map to the gait phase learned at every heel strike), which follows a cadence
change within the stride instead of one stride or more later; the DMP period follows its phase
rate (tau = 1 / omega, Eq. 6) and the DMP phase is locked to it (gain ``thigh_phase_gain``).
When the thigh phase is not available (no IMU, NaN, not learned yet, standing, or more than
``thigh_phase_max_dev`` of a cycle away from the heel-strike phase) the heel-strike phase
``2 pi (t - t_strike) / T`` is used: the stride estimate sets the period and the lock gain
is ``phase_gain``. The lock may stop the DMP phase but never runs it backwards. The ILC
update of a cycle whose stride differs from the one before can be de-weighted
(``ilc_transient_change``): the transient of a cadence change does not repeat, so learning it
costs the cycles after it (docs/runtime.md, "Phase estimation and cadence changes", has the
measurements). With ``ilc_harmonics`` the learned table is low-pass filtered after every
update (only the first harmonics of the gait cycle kept: a zero-phase Q-filter), so its
high-harmonic, bin-to-bin part cannot grow into ``ilc_bound``. The DMP's forcing term is
read from a table (``forcing_table`` points) and
the ILC in plain floats: one :meth:`CoDMPReference.update` costs about 9 µs. Online
incremental regression
(Eqs. 8-10, the DMP layer's :class:`~exo_codmp.dmp.FullRLS`), optional, updates the shape from
the wearer's knee, estimated as ``q_exo - tau_int / k_cuff`` (the cuff's deflection removed);
the new weights are installed at heel strikes only, so the reference never jumps mid-stride.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from exo_codmp.errors import InputError
from exo_codmp.runtime.codmp_options import CoDMPOptions
from exo_codmp.runtime.reference import (
    INVALID_REFERENCE,
    Measurements,
    Reference,
    make_reference,
)
from exo_codmp.signals.gait_phase import (
    TWO_PI,
    StrideMeanClock,
    ThighPhaseEstimator,
    phase_difference,
)
from exo_codmp.units import RAD_PER_DEG

__all__ = ["CoDMPReference", "StrideMeanClock", "codmp_factory"]


class CoDMPReference:
    """The Co-DMP reference generator: a fitted knee DMP coupled to the measured interaction
    torque, its ILC feedforward learned cycle by cycle, its phase locked to the gait.

    ``dmp`` is a fitted :class:`~exo_codmp.dmp.PeriodicDMP` of the knee (degrees), ``ilc`` a
    :class:`~exo_codmp.dmp.PhaseILC` (None: a new one with the paper's gains) and ``options``
    a :class:`~exo_codmp.runtime.codmp_options.CoDMPOptions`. The module docstring has the
    equations; ``docs/runtime.md`` ("The Co-DMP generator's options") what each option does.
    """

    name = "codmp"

    def __init__(self, dmp: Any, ilc: Any = None, options: CoDMPOptions | None = None) -> None:
        from exo_codmp.dmp import PhaseILC

        if not getattr(dmp, "fitted", False):
            raise InputError("the DMP is not fitted", key="reference.model")
        o = CoDMPOptions() if options is None else options
        self.options = o
        forcing_table = o.forcing_table
        self.dmp = dmp
        if forcing_table == "auto":
            # a table rebuild costs ~1 ms: not at every heel strike of the online regression
            forcing_table = None if o.online_regression else 4096
        try:
            dmp.use_forcing_table(forcing_table)
        except InputError as err:
            raise InputError(err.message, key="reference.forcing_table") from err
        self.ilc = PhaseILC() if ilc is None else ilc
        gains: tuple[tuple[str, float | None], ...] = (
            ("Q", o.ilc_Q), ("L", o.ilc_L), ("c", o.ilc_c), ("bound", o.ilc_bound))
        for name, val in gains:
            if val is not None:
                setattr(self.ilc, name, float(val))
        if self.ilc.bound is not None:
            self.ilc.feedforward = np.clip(self.ilc.feedforward, -self.ilc.bound,
                                           self.ilc.bound)
        self.coupling_sign = o.coupling_sign
        self.lever_arm_m = o.lever_arm_m
        self.interaction_sign = o.interaction_sign
        self.c1 = o.c1
        self.c2 = o.c2
        self.e_max_n = o.e_max_n
        self.spike_gate_n = o.spike_gate_n
        self.spike_hold_s = o.spike_hold_s
        self.phase_gain = o.phase_gain
        self.cuff_stiffness = o.cuff_stiffness_nm_rad
        self.model_period_s = float(dmp.period_s)
        self.stride_window = o.stride_window
        self.gait = StrideMeanClock(
            o.period_s if o.period_s is not None else self.model_period_s,
            window=self.stride_window)
        self.thigh: ThighPhaseEstimator | None = (
            ThighPhaseEstimator(**(o.thigh_options or {})) if o.thigh_phase else None)
        self.thigh_phase_gain = o.thigh_phase_gain
        self.thigh_phase_max_dev = o.thigh_phase_max_dev
        self._max_dev_rad = TWO_PI * self.thigh_phase_max_dev
        self._w_model = TWO_PI / float(dmp.period_s)
        self.ilc_transient_change = o.ilc_transient_change
        self.ilc_weight_last = 1.0
        self.ilc_cadence_scaled = o.ilc_cadence_scaled
        self.ilc_cadence_power = o.ilc_cadence_power
        self.cadence_coef = 0.0  # N: the learned coefficient of the cadence-scaled shape
        self._shape: list[float] = []
        if o.ilc_cadence_scaled:
            self._shape = self._curvature_shape(self.ilc.n_bins)
        self._shape_per_rad = self.ilc.n_bins / TWO_PI
        self.ilc_harmonics = o.ilc_harmonics
        self._lowpass: np.ndarray | None = None
        if o.ilc_harmonics is not None:
            self._lowpass = self._harmonic_lowpass(self.ilc.n_bins, o.ilc_harmonics)
        self._ilc0 = self.ilc.to_dict()
        self._weights0 = dmp.weights.copy()
        self.rls: Any = None
        if o.online_regression:
            from exo_codmp.dmp import FullRLS

            self.rls = FullRLS(dmp.centers, dmp.h, dmp.r, weights=dmp.weights,
                               memory_cycles=o.memory_cycles)
        self.memory_cycles = o.memory_cycles
        self._reset_state(0.0)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_model_file(
        cls, path: str | Path, *, pair: int | None = None, participant: str = "P1",
        **options: Any,
    ) -> CoDMPReference:
        """Load ``model.json`` of ``exo-codmp fit`` and take one participant's DMP.

        Parameters
        ----------
        pair:
            The pair to use (default: the first in the file).
        participant:
            Role ``"P1"``/``"P2"`` or the participant's id.
        """
        from exo_codmp.dmp import PhaseILC
        from exo_codmp.evaluation import load_model

        model = load_model(path)
        pairs = [p for p in model.pairs if pair is None or p.pair == pair]
        if not pairs:
            raise InputError(f"no pair {pair} in the model {str(path)!r} (pairs: "
                             f"{', '.join(str(p.pair) for p in model.pairs)})",
                             key="reference.pair")
        fp = pairs[0]
        part = fp.participants.get(participant)
        if part is None:
            for cand in fp.participants.values():
                if cand.id == participant:
                    part = cand
        if part is None:
            raise InputError(f"no participant {participant!r} in pair {fp.pair} of the model "
                             f"{str(path)!r}", key="reference.participant")
        learner = model.learner or {}
        ilc = fp.ilc
        if ilc is None:
            ilc = PhaseILC(**{k: learner[k] for k in ("Q", "L", "c") if k in learner})
        defaults = {"coupling_sign": part.coupling_sign, "c1": float(learner.get("c1", 1.0)),
                    "c2": float(learner.get("c2", 0.0))}
        opts = CoDMPOptions.from_mapping({**defaults, **options}, prefix="reference")
        return cls(part.dmp, ilc, opts)

    # ------------------------------------------------------------------ protocol
    def _reset_state(self, t_s: float) -> None:
        self.gait.reset(t_s)
        self._t_prev = t_s
        self._yd_prev = math.nan
        self._C_prev = 0.0
        self._e_acc = 0.0
        self._gate_since = math.nan
        self.cycles = 0
        self.spikes_rejected = 0
        self.last_e_n = 0.0
        self.last_C = 0.0
        self._reg_prev: tuple[float, float] | None = None
        self.thigh_ticks = 0
        self._thigh_on = False
        if self.thigh is not None:
            self.thigh.reset(self.gait.period_s)

    def reset(self, t_s: float, measurements: Measurements) -> None:
        """Start at ``t_s``: the DMP from the measured knee (at rest), phase 0, ILC kept."""
        self._reset_state(t_s)
        y0 = measurements.knee_rad / RAD_PER_DEG if math.isfinite(measurements.knee_rad) else None
        self.dmp.reset(y0=y0, z0=0.0, phase=0.0)
        self._set_period(self.gait.period_s)

    def reset_learning(self) -> None:
        """Forget what was learned online (ILC feedforward and regression) since loading."""
        from exo_codmp.dmp import PhaseILC

        self.ilc = PhaseILC.from_dict(self._ilc0)
        self.cadence_coef = 0.0
        self.dmp.set_weights(self._weights0)
        if self.rls is not None:
            from exo_codmp.dmp import FullRLS

            self.rls = FullRLS(self.dmp.centers, self.dmp.h, self.dmp.r,
                               weights=self._weights0, memory_cycles=self.memory_cycles)

    def _curvature_shape(self, n_bins: int) -> list[float]:
        """``d2y/dphi2`` of the model's own cycle at the ILC's bin centres, unit RMS."""
        per = self.model_period_s
        n = 2000
        y = self.dmp.rollout(np.arange(3 * n) * (per / n))[-n:]  # the settled 3rd cycle
        centres = (np.arange(n_bins) + 0.5) * (TWO_PI / n_bins)
        yb = np.interp(centres, np.arange(n) * (TWO_PI / n), y, period=TWO_PI)
        d2 = (np.roll(yb, -1) - 2.0 * yb + np.roll(yb, 1)) / (TWO_PI / n_bins) ** 2
        rms = float(np.sqrt(np.mean(d2 * d2)))
        if not (math.isfinite(rms) and rms > 0.0):
            raise InputError("the model's knee curve has no curvature to scale",
                             key="reference.ilc_cadence_scaled")
        return [float(v) for v in d2 / rms]

    @staticmethod
    def _harmonic_lowpass(n_bins: int, harmonics: int) -> np.ndarray:
        """The (n_bins, n_bins) matrix that keeps harmonics 0..``harmonics`` of the gait
        cycle of a per-bin table: a zero-phase low-pass Q-filter (circular, idempotent)."""
        if harmonics > n_bins // 2:
            raise InputError(f"must be <= {n_bins // 2} (half the ILC's {n_bins} phase bins), "
                             f"got {harmonics}", key="reference.ilc_harmonics")
        spec = np.fft.rfft(np.eye(n_bins), axis=0)
        spec[harmonics + 1:] = 0.0
        return np.asarray(np.fft.irfft(spec, n=n_bins, axis=0))

    def _cadence_update(self, weight: float) -> None:
        """Eq. 16 for the cadence-scaled channel: the part of the cycle's error along
        ``s y''(phi)`` (``s = (omega_stride / omega_model)^p``) is taken out of the ILC
        table's update and learned by the channel's coefficient (same Q, L, weight)."""
        ilc = self.ilc
        e = ilc.cycle_error()
        st = self.gait.strides
        if e is None or not st:
            return
        v = (self.model_period_s / st[-1]) ** self.ilc_cadence_power * np.array(self._shape)
        proj = float(e @ v / (v @ v))
        ilc.remove_from_cycle(proj * v)
        new = ilc.Q * (self.cadence_coef + ilc.L * proj)
        if ilc.bound is not None:
            new = min(ilc.bound, max(-ilc.bound, new))
        self.cadence_coef += weight * (new - self.cadence_coef)

    def _ilc_weight(self) -> float:
        """Weight of the cycle just ended in the ILC update: 1 at a steady cadence, less when
        its stride differs from the one before by more than ``ilc_transient_change``."""
        rel0 = self.ilc_transient_change
        st = self.gait.strides
        if rel0 is None or len(st) < 2:
            return 1.0
        r = (st[-1] / st[-2] - 1.0) / rel0
        w = 1.0 / (1.0 + r * r)
        self.ilc_weight_last = w
        return w

    def _set_period(self, period_s: float) -> None:
        if period_s != self.dmp.period_s:
            self.dmp.period_s = float(period_s)  # tau = T / 2 pi (Eq. 6); caches follow

    def _force_error(self, t_s: float, tau_nm: float) -> float:
        """e = -F (N), F = sign * tau / lever arm, spike-gated and bounded (Eq. 17)."""
        if not math.isfinite(tau_nm):
            return self.last_e_n  # hold the last value: the safety layer faults on NaN
        e = -self.interaction_sign * tau_nm / self.lever_arm_m
        if abs(e - self.last_e_n) > self.spike_gate_n:
            if math.isnan(self._gate_since):
                self._gate_since = t_s
            if t_s - self._gate_since <= self.spike_hold_s:
                self.spikes_rejected += 1
                return self.last_e_n
        self._gate_since = math.nan
        e = min(self.e_max_n, max(-self.e_max_n, e))
        self.last_e_n = e
        return e

    def update(self, t_s: float, dt_s: float, measurements: Measurements) -> Reference:
        """One tick (module docstring): gait phase, coupling, DMP step, derivatives."""
        if not dt_s > 0.0 or dt_s == math.inf:
            return INVALID_REFERENCE
        dmp = self.dmp
        ilc = self.ilc
        gait = self.gait
        gphase, strike = gait.update(t_s, measurements.heel_force_n)
        thigh = self.thigh
        if strike:
            w_ilc = self._ilc_weight()
            if self.ilc_cadence_scaled:
                self._cadence_update(w_ilc)
            ilc.end_cycle(w_ilc)  # Eq. 16 at the end of every gait cycle
            lp = self._lowpass
            if lp is not None:  # the Q-filter's low-pass: Q P (F_c + L e), then the bound
                ff = lp @ ilc.feedforward
                b = ilc.bound
                ilc.feedforward = ff if b is None else np.clip(ff, -b, b)
            self.cycles += 1
            if self.rls is not None and self.cycles >= 2:
                dmp.set_weights(self.rls.weights)
            if thigh is not None:
                thigh.heel_strike(gait.last_strike_s, gait.period_s)
            if not self._thigh_on:
                self._set_period(gait.period_s)
        # the within-stride phase of the thigh IMU, when it is learned and agrees with the
        # heel-strike phase; else the heel-strike phase (module docstring)
        on = False
        if thigh is not None:
            hph = thigh.update(t_s, dt_s, measurements.hip_rad)
            if hph == hph:
                on = abs(phase_difference(hph - gphase)) <= self._max_dev_rad
        if on:
            target = hph
            gain = self.thigh_phase_gain
            self.thigh_ticks += 1
            w = thigh.omega_rad_s  # type: ignore[union-attr]
            if abs(w * dmp.tau - 1.0) > 1e-3:  # tau = 1 / omega (Eq. 6)
                dmp.period_s = TWO_PI / w
        else:
            target = gphase
            gain = self.phase_gain if gait.strikes > 0 else 0.0
            if self._thigh_on:
                self._set_period(gait.period_s)
        self._thigh_on = on
        e = self._force_error(t_s, measurements.interaction_torque_nm)
        ph = dmp.phase
        C = ilc.coupling_record(ph, e)  # Eq. 15, and the error recorded for Eq. 16
        if self.ilc_cadence_scaled:  # + the cadence-scaled channel, read like F_c
            sh = self._shape
            nb = len(sh)
            xb = ph * self._shape_per_rad - 0.5
            j0 = math.floor(xb)
            a = xb - j0
            j0 %= nb
            C += (self.cadence_coef * (dmp.tau * self._w_model) ** -self.ilc_cadence_power
                  * ((1.0 - a) * sh[j0] + a * sh[j0 + 1 if j0 + 1 < nb else 0]))
        C *= self.coupling_sign
        C_dot = (C - self._C_prev) / dt_s
        self._C_prev = C
        self.last_C = C
        y = dmp.step(dt_s, C, C_dot, self.c1, self.c2)
        # phase lock of the DMP to the gait phase (first order, gain 1/s)
        if gain > 0.0:
            err = phase_difference(target - dmp.phase)
            k = gain * dt_s
            corr = (k if k < 1.0 else 1.0) * err
            back = -dt_s / dmp.tau  # the step's own advance: the lock may stop, never reverse
            ph_new = dmp.phase + (corr if corr > back else back)
            if ph_new >= TWO_PI:
                ph_new -= TWO_PI
            elif ph_new < 0.0:
                ph_new += TWO_PI
            dmp.phase = ph_new
        tau = dmp.tau
        yd = (dmp.z + self.c1 * C) / tau  # Eq. 11: tau y' = z + c1 C   (deg/s)
        ydd = 0.0 if self._yd_prev != self._yd_prev else (yd - self._yd_prev) / dt_s
        self._yd_prev = yd
        if self.rls is not None:
            self._regress(dt_s, measurements)
        if not (y + yd + ydd) - (y + yd + ydd) == 0.0:  # not finite
            return INVALID_REFERENCE
        return make_reference(y * RAD_PER_DEG, yd * RAD_PER_DEG, ydd * RAD_PER_DEG, dmp.phase,
                              True, strike)

    def _regress(self, dt_s: float, m: Measurements) -> None:
        """Eqs. 7-10 on the wearer's knee estimate (deg), finite differences for y', y''."""
        q = m.knee_rad
        tau_i = m.interaction_torque_nm
        if not (math.isfinite(q) and math.isfinite(tau_i)):
            self._reg_prev = None
            return
        y = (q - self.interaction_sign * tau_i / self.cuff_stiffness) / RAD_PER_DEG
        prev = self._reg_prev
        if prev is None:
            self._reg_prev = (y, math.nan)
            return
        yd = (y - prev[0]) / dt_s
        self._reg_prev = (y, yd)
        if math.isnan(prev[1]):
            return
        ydd = (yd - prev[1]) / dt_s
        d = self.dmp
        tau = d.tau
        f_target = tau * tau * ydd - d.alpha * (d.beta * (d.goal - y) - tau * yd)  # Eq. 7
        self.rls.update(d.phase, f_target, dt_s)

    def summary(self) -> dict[str, Any]:
        return {
            "generator": self.name,
            "cycles": self.cycles,
            "heel_strikes": self.gait.strikes,
            "period_s": self.gait.period_s,
            "stride_window": self.stride_window,
            "model_period_s": self.model_period_s,
            "spikes_rejected": self.spikes_rejected,
            "lever_arm_m": self.lever_arm_m,
            "online_regression": self.rls is not None,
            "ilc_feedforward_max_abs": float(abs(self.ilc.feedforward).max()),
            "ilc_transient_change": self.ilc_transient_change,
            "ilc_cadence_scaled": self.ilc_cadence_scaled,
            "ilc_cadence_coef": self.cadence_coef,
            "ilc_harmonics": self.ilc_harmonics,
            "thigh_phase": self.thigh is not None,
            "thigh_phase_ready": bool(self.thigh is not None and self.thigh.ready),
            "thigh_phase_ticks": self.thigh_ticks,
            "thigh_strides_learned": 0 if self.thigh is None else self.thigh.strides_learned,
        }


def codmp_factory(**options: Any) -> CoDMPReference:
    """Entry-point factory: ``model`` (path to model.json), ``pair``, ``participant``, and the
    options of :class:`~exo_codmp.runtime.codmp_options.CoDMPOptions`."""
    model = options.pop("model", None)
    if model is None:
        raise InputError("the codmp generator needs 'model' (a model.json of exo-codmp fit)",
                         key="reference.model")
    try:
        return CoDMPReference.from_model_file(model, **options)
    except TypeError as err:  # pair or participant of the wrong type (the typed signature)
        raise InputError(f"bad options for the 'codmp' generator: {err}",
                         key="reference") from err
