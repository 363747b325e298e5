"""Weights q1..q4 of J from allowed RMS values, and the RMS values a set of weights gives.

The paper chooses the weighting factors from "the maximum allowed variance of the output
variables". The four quantities of J (``fullcar.design``) and their RMS values:

* body heave acceleration acc5 [m/s2],
* suspension working space: the largest RMS suspension deflection of the four corners [m],
* tire deflection: the largest RMS z_i - z0_i of the four corners [m],
* actuator force: the largest RMS force of the four corners [N],

evaluated on the linear sampled closed loop at the sample instants (``fullcar.loops``): on
the design road model (the shaping filter, a Lyapunov covariance), or on a stochastic road
as the RoadInput FMU generates it (``road=RoadSettings(...)``: ISO 8608 line spectrum, front-rear
delay, left/right coherence), which is what a co-simulation with the linear plant records.
Sensors are noise-free, as the plant's outputs in a co-simulation are.

``weights_for_limits`` starts from Bryson's rule, q_j = 1 / allowed_j^2, and iterates
q_j <- q_j (rms_j / allowed_j)^2 (normalized so that sum q_j allowed_j^2 = 4, which leaves
Bryson's weights unchanged). A common factor of the weights does not change the gain, so
only three ratios are free and not all four limits can be met with equality: the fixed point
makes the ratio rms_j / allowed_j equal (= gamma) for the quantities whose weights stay
positive and drives the weights of the others (ratio below gamma) to zero. That is the
min-max design: the smallest gamma with rms_j <= gamma allowed_j for all j. The limits are
met iff gamma <= 1 (the binding quantities then sit at gamma of their limits, the largest
uniform margin; limits within the tolerance of the achievable boundary count as met);
gamma > 1 shows them infeasible for this controller family, and the binding quantities are
the conflicting ones. (For the LQR the LQ weights trace the
Pareto front of the achievable sums of squares; with the largest of four corners as the
quantity the verdict is for this four-weight family.)
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from .design import (N_AUG, AugmentedModel, DesignError, LqgDesign, LqgSettings, LqrDesign, SampledModel,
                     _gain_cost, augmented_model, kalman_gain, lqr_gain, observability_rank, sampled_model,
                     zoh_cost)
from .loops import closed_loop, design_rms, lqg_controller, lqr_controller, road_rms
from .model import N_CORNER
from .params import ParameterError, VehicleParams
from .road import RoadSettings
from .threads import single_threaded

QUANTITIES: tuple[str, ...] = ("body_acceleration", "suspension_travel", "tire_deflection", "actuator_force")
UNITS: tuple[str, ...] = ("m/s2", "m", "m", "N")
CONTROLLERS: tuple[str, ...] = ("lqr", "lqg")
_LABELS = ("body acceleration", "suspension travel", "tire deflection", "actuator force")


@dataclass(frozen=True)
class Weights:
    """The weights q1..q4 of J (body acceleration, suspension deflection, tire deflection, force)."""

    q1: float
    q2: float
    q3: float
    q4: float

    @classmethod
    def table3(cls) -> "Weights":
        """The paper's Table 3 (the LqgController defaults)."""
        s = LqgSettings()
        return cls(s.q1, s.q2, s.q3, s.q4)

    @classmethod
    def of(cls, settings: LqgSettings) -> "Weights":
        """The weights of ``settings``."""
        return cls(settings.q1, settings.q2, settings.q3, settings.q4)

    def as_array(self) -> np.ndarray:
        return np.array([self.q1, self.q2, self.q3, self.q4])

    def applied_to(self, settings: LqgSettings) -> LqgSettings:
        """``settings`` with these weights."""
        return replace(settings, q1=self.q1, q2=self.q2, q3=self.q3, q4=self.q4)

    def __str__(self) -> str:
        return f"q1 = {self.q1:.6g}, q2 = {self.q2:.6g}, q3 = {self.q3:.6g}, q4 = {self.q4:.6g}"


@dataclass(frozen=True)
class RmsLimits:
    """Allowed RMS values (each > 0)."""

    body_acceleration: float  # [m/s2]
    suspension_travel: float  # [m], each corner
    tire_deflection: float  # [m], each corner
    actuator_force: float  # [N], each corner

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value <= 0.0:
                raise ParameterError(f"allowed RMS {f.name} = {value!r} must be a finite number > 0")

    def as_array(self) -> np.ndarray:
        return np.array([getattr(self, q) for q in QUANTITIES])


@dataclass(frozen=True)
class RmsValues:
    """RMS values of the closed loop; each per-corner quantity is the largest of its four corners."""

    body_acceleration: float  # [m/s2]
    suspension_travel: float  # [m]
    tire_deflection: float  # [m]
    actuator_force: float  # [N]
    corners: dict[str, tuple[float, ...]] = field(default_factory=dict, compare=False)

    @classmethod
    def from_outputs(cls, rms: np.ndarray) -> "RmsValues":
        """From the 13 performance RMS values of ``fullcar.loops`` (acc5, zr1..4, tire1..4, u1..4)."""
        groups = {name: tuple(float(v) for v in rms[1 + N_CORNER * i:1 + N_CORNER * (i + 1)])
                  for i, name in enumerate(QUANTITIES[1:])}
        return cls(float(rms[0]), *(max(groups[q]) for q in QUANTITIES[1:]), corners=groups)

    def as_array(self) -> np.ndarray:
        return np.array([getattr(self, q) for q in QUANTITIES])

    def __str__(self) -> str:
        return "\n".join(f"{label:<18} {getattr(self, q):.4g} {unit}"
                         for label, q, unit in zip(_LABELS, QUANTITIES, UNITS))


class _Evaluator:
    """RMS values of the closed loop for many weight sets (what does not depend on q, once)."""

    def __init__(self, vehicle: VehicleParams, settings: LqgSettings, controller: str,
                 road: RoadSettings | None):
        if controller not in CONTROLLERS:
            raise ValueError(f"controller {controller!r} must be one of {', '.join(CONTROLLERS)}")
        self.vehicle, self.settings, self.controller, self.road = vehicle, settings, controller, road
        base = sampled_model(vehicle, settings)
        # the discrete cost is linear in the continuous weight: one Van Loan integral per term
        unit = augmented_model(vehicle, replace(settings, q1=1.0, q2=1.0, q3=1.0, q4=1.0))
        czd = np.hstack((unit.Cz, unit.Dz))
        rows = (slice(0, 1), slice(1, 1 + N_CORNER), slice(1 + N_CORNER, 1 + 2 * N_CORNER),
                slice(1 + 2 * N_CORNER, 1 + 3 * N_CORNER))
        self.terms = []
        for r in rows:
            W = czd[r].T @ czd[r]
            _, _, Qd, Rd, Nd = zoh_cost(unit.A, unit.B, W, settings.sample_period)
            self.terms.append((Qd, Rd, Nd))
        self.base = base
        self._K = None
        self.kalman = None
        if controller == "lqg":
            rank = observability_rank(base.Phi, base.model.C)
            if rank < N_AUG:
                raise DesignError(f"design model not observable from the sensors: rank {rank} of {N_AUG}")
            self.kalman = kalman_gain(base)

    def sampled(self, q: np.ndarray) -> SampledModel:
        Qd, Rd, Nd = (sum(qj * t[k] for qj, t in zip(q, self.terms)) for k in range(3))
        s = Weights(*map(float, q)).applied_to(self.settings)
        am: AugmentedModel = replace(self.base.model, Qz=np.diag([s.q1] + [s.q2] * 4 + [s.q3] * 4 + [s.q4] * 4))
        return replace(self.base, settings=s, model=am, Qd=0.5 * (Qd + Qd.T), Rd=0.5 * (Rd + Rd.T), Nd=Nd)

    def gain(self, sm: SampledModel) -> tuple[np.ndarray, np.ndarray]:
        """The LQR gain for ``sm``: Hewer's policy iteration from the last gain, else ``lqr_gain``.

        Successive weight sets are close, so a few Lyapunov solves (quadratic convergence)
        replace the Riccati solver; any stabilizing gain is a valid start.
        """
        if self._K is not None:
            K = self._K
            for _ in range(30):
                S = _gain_cost(sm.Phi, sm.Gamma, sm.Qd, sm.Rd, sm.Nd, K)
                K_new = np.linalg.solve(sm.Rd + sm.Gamma.T @ S @ sm.Gamma, sm.Gamma.T @ S @ sm.Phi + sm.Nd.T)
                step = np.max(np.abs(K_new - K))
                K = K_new
                if step <= 1e-11 * np.max(np.abs(K)):
                    self._K = K
                    return K, _gain_cost(sm.Phi, sm.Gamma, sm.Qd, sm.Rd, sm.Nd, K)
        K, S = lqr_gain(sm)
        self._K = K
        return K, S

    def rms(self, q: np.ndarray) -> RmsValues:
        sm = self.sampled(q)
        K, S = self.gain(sm)
        if self.controller == "lqr":
            ctrl = lqr_controller(LqrDesign(sampled=sm, K=K, S=S))
        else:
            M, P = self.kalman
            ctrl = lqg_controller(LqgDesign(settings=sm.settings, model=sm.model, Phi=sm.Phi, Gamma=sm.Gamma,
                                            Qd=sm.Qd, Rd=sm.Rd, Nd=sm.Nd, K=K, S=S, M=M, P=P, Wd=sm.Wd, Vd=sm.Vd))
        loop = closed_loop(sm, ctrl)
        try:
            values = design_rms(loop) if self.road is None else road_rms(loop, self.road)
        except ValueError as exc:  # an unstable loop
            raise DesignError(f"weights {Weights(*q)}: {exc}") from None
        return RmsValues.from_outputs(values)


def _inputs(vehicle, settings):
    return (VehicleParams() if vehicle is None else vehicle), (LqgSettings() if settings is None else settings)


@single_threaded
def rms_of_weights(weights: Weights | None = None, vehicle: VehicleParams | None = None,
                   settings: LqgSettings | None = None, *, controller: str = "lqg",
                   road: RoadSettings | None = None) -> RmsValues:
    """RMS values of the closed loop with weights ``weights`` (default: Table 3).

    Parameters
    ----------
    weights : Weights, optional
        q1..q4; default the paper's Table 3.
    vehicle : VehicleParams, optional
        Default: the paper's vehicle.
    settings : LqgSettings, optional
        Sampling, design road model, sensor noise (for the LQG's filter) and the rest; its
        own weights are replaced by ``weights``.
    controller : {"lqg", "lqr"}
        The LQG (Kalman filter on the sensors) or the full-state LQR loop.
    road : RoadSettings, optional
        Evaluate on this stochastic road (as the RoadInput FMU makes it) instead of the
        design road model.

    Raises
    ------
    DesignError
        If the design fails for these weights.

    Examples
    --------
    >>> r = rms_of_weights(controller="lqr")      # Table 3, design road model
    >>> round(r.body_acceleration, 3), round(r.actuator_force, 1)
    (0.564, 67.7)
    """
    vehicle, settings = _inputs(vehicle, settings)
    weights = Weights.of(settings) if weights is None and settings is not None else weights
    weights = Weights.table3() if weights is None else weights
    return _Evaluator(vehicle, settings, controller, road).rms(weights.as_array())


def bryson_weights(limits: RmsLimits) -> Weights:
    """Bryson's rule: q_j = 1 / allowed_j^2."""
    return Weights(*(1.0 / limits.as_array() ** 2))


@dataclass(frozen=True)
class WeightsResult:
    """What ``weights_for_limits`` found.

    ``gamma`` is the largest ratio rms / allowed of the min-max design; ``feasible`` when
    gamma <= 1 + tolerance (the iteration decides gamma to its tolerance, so limits on the
    achievable boundary count as met; ``rms`` then exceeds them by at most that much);
    ``binding`` are the quantities at that ratio (within the tolerance).
    """

    weights: Weights
    rms: RmsValues
    limits: RmsLimits
    gamma: float
    feasible: bool
    binding: tuple[str, ...]
    converged: bool
    iterations: int
    start: Weights
    controller: str
    road: str

    @property
    def ratios(self) -> dict[str, float]:
        """rms / allowed per quantity."""
        return dict(zip(QUANTITIES, self.rms.as_array() / self.limits.as_array()))

    def __str__(self) -> str:
        lines = [f"weights for {self.controller.upper()} on {self.road}: {self.weights}",
                 f"(Bryson start: {self.start}; {self.iterations} iterations"
                 f"{'' if self.converged else ', NOT converged'})",
                 f"{'quantity':<18} {'allowed':>10} {'rms':>10} {'rms/allowed':>12}"]
        for label, q, unit in zip(_LABELS, QUANTITIES, UNITS):
            mark = "  binding" if q in self.binding else ""
            lines.append(f"{label:<18} {getattr(self.limits, q):>10.4g} {getattr(self.rms, q):>10.4g} "
                         f"{self.ratios[q]:>12.3f}  [{unit}]{mark}")
        names = ", ".join(_LABELS[QUANTITIES.index(q)] for q in self.binding)
        if self.feasible and self.gamma <= 1.0:
            lines.append(f"all limits met; binding ({names}) at {self.gamma:.3f} of their limits")
        elif self.feasible:
            lines.append(f"limits met within the tolerance: they lie on the achievable boundary; binding "
                         f"({names}) at {self.gamma:.3f} of their limits")
        else:
            lines.append(f"INFEASIBLE: {names} cannot be within their limits together; the best "
                         f"weights reach {self.gamma:.3f} times them")
        return "\n".join(lines)


@single_threaded
def weights_for_limits(limits: RmsLimits, vehicle: VehicleParams | None = None,
                       settings: LqgSettings | None = None, *, controller: str = "lqg",
                       road: RoadSettings | None = None, tolerance: float = 1e-2,
                       max_iterations: int = 200) -> WeightsResult:
    """Weights q1..q4 whose closed loop meets the allowed RMS values, or the proof it cannot.

    Bryson's rule, then multiplicative updates to the min-max design (module docstring).

    Parameters
    ----------
    limits : RmsLimits
        Allowed RMS values.
    vehicle, settings, controller, road
        As for :func:`rms_of_weights` (the weights of ``settings`` are not used).
    tolerance : float
        Relative: the binding ratios agree within it, the others' weights are negligible.
    max_iterations : int
        Iterations allowed; the best design found is returned (``converged`` False).

    Returns
    -------
    WeightsResult

    Raises
    ------
    DesignError
        If a design along the way fails.

    Examples
    --------
    >>> res = weights_for_limits(RmsLimits(0.55, 0.011, 0.0065, 100.0), controller="lqr")
    >>> res.feasible, res.binding
    (True, ('body_acceleration', 'tire_deflection', 'actuator_force'))
    """
    vehicle, settings = _inputs(vehicle, settings)
    evaluator = _Evaluator(vehicle, settings, controller, road)
    a = limits.as_array()
    start = bryson_weights(limits)
    q = start.as_array()
    best = None
    converged = False
    iterations = 0
    for iterations in range(1, max_iterations + 1):
        rms = evaluator.rms(q)
        r = rms.as_array() / a
        gamma = float(r.max())
        if best is None or gamma < best[0]:
            best = (gamma, q.copy(), rms)
        share = q * a**2 / np.sum(q * a**2)
        on_front = np.abs(r / gamma - 1.0) <= tolerance
        negligible = share <= tolerance * 1e-3
        if np.all(on_front | negligible):
            converged = True
            best = (gamma, q.copy(), rms)
            break
        q = q * (r / gamma) ** 2
        q = np.maximum(q * 4.0 / np.sum(q * a**2), 1e-300)
    gamma, q, rms = best
    r = rms.as_array() / a
    binding = tuple(name for name, ratio in zip(QUANTITIES, r) if ratio >= gamma * (1.0 - tolerance))
    road_text = "the design road model" if road is None else (
        f"the {road.profile} road (class {road.iso_class}, {road.speed:g} m/s)" if road.profile == "iso8608"
        else f"the {road.profile} road at {road.speed:g} m/s")
    return WeightsResult(weights=Weights(*map(float, q)), rms=rms, limits=limits, gamma=gamma,
                         feasible=bool(gamma <= 1.0 + tolerance), binding=binding, converged=converged,
                         iterations=iterations, start=start, controller=controller, road=road_text)


__all__ = ["CONTROLLERS", "QUANTITIES", "RmsLimits", "RmsValues", "Weights", "WeightsResult", "bryson_weights",
           "rms_of_weights", "weights_for_limits"]
