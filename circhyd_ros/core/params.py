"""Every tunable quantity of the package, declared once.

Each parameter group is a frozen dataclass whose fields carry a :class:`ParameterSpec`
(description, unit, inclusive range, read-only flag, allowed choices).  The ROS layer
declares its parameters from these specs, the YAML loader and the command line validate
against them, so a name, default or bound is written in exactly one place.

Values are SI with angles in radians (REP 103) unless the name says otherwise
(``amplitude_deg``).  Table 2 of the paper gives the plant; what the paper leaves out is
documented at the field with its source or reasoning.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence


class ParameterError(ValueError):
    """An invalid parameter value; the message names the parameter and what to fix."""


@dataclass(frozen=True)
class ParameterSpec:
    """Declaration of one parameter: what ROS needs for a ParameterDescriptor.

    ``low`` and ``high`` bound the value, inclusive; for a list they bound every element (see
    :func:`elements_like`), which a ROS descriptor cannot express, so there the range is in the
    description.
    """

    name: str
    default: Any
    description: str
    unit: str = ""
    low: float | None = None
    high: float | None = None
    read_only: bool = False
    choices: tuple[str, ...] | None = None

    @property
    def kind(self) -> type:
        """Python type of the value (bool, int, float, str, or list of float)."""
        if isinstance(self.default, (list, tuple)):
            return list
        return type(self.default)

    def check(self, value: Any) -> str | None:
        """Reason why ``value`` is not acceptable, or None."""
        kind = self.kind
        if kind is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return f"{self.name} must be a number (got {value!r})"
            if not math.isfinite(value):
                return f"{self.name} must be finite (got {value!r})"
        elif kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                return f"{self.name} must be an integer (got {value!r})"
        elif kind is bool:
            if not isinstance(value, bool):
                return f"{self.name} must be true or false (got {value!r})"
        elif kind is str:
            if not isinstance(value, str):
                return f"{self.name} must be a string (got {value!r})"
            if self.choices is not None and value not in self.choices:
                return f"{self.name} must be one of {', '.join(self.choices)} (got {value!r})"
            if self.choices is None and not value.strip():
                return f"{self.name} must not be empty"
            if "\x00" in value:        # a ROS (CDR) string ends at its first NUL: no message could carry it
                return f"{self.name} must not contain a NUL character (got {value!r})"
            return None
        elif kind is list:
            if not isinstance(value, (list, tuple)):
                return f"{self.name} must be a list of numbers (got {value!r})"
            for item in value:
                if isinstance(item, bool) or not isinstance(item, (int, float)) or not math.isfinite(item):
                    return f"{self.name} must hold finite numbers only (got {item!r})"
            for i, item in enumerate(value):
                problem = self._bound_problem(f"{self.name}[{i}]", item)
                if problem is not None:
                    return f"{problem} (allowed for every element: {range_text(self.low, self.high, self.unit)})"
            return None
        if kind in (int, float):
            return self._bound_problem(self.name, value)
        return None

    def _bound_problem(self, label: str, value: float) -> str | None:
        """Why the number ``value`` (of ``label``) is outside [low, high], or None."""
        if self.low is not None and value < self.low:
            return f"{label} = {value!r} is below its minimum {self.low!r} {self.unit}".rstrip()
        if self.high is not None and value > self.high:
            return f"{label} = {value!r} is above its maximum {self.high!r} {self.unit}".rstrip()
        return None


def quantity(default: Any, description: str, unit: str = "", low: float | None = None,
             high: float | None = None, *, read_only: bool = False,
             choices: Sequence[str] | None = None) -> Any:
    """A dataclass field carrying its :class:`ParameterSpec` (name filled in later)."""
    spec = ParameterSpec("", default, description, unit, low, high, read_only,
                         tuple(choices) if choices is not None else None)
    if isinstance(default, (list, tuple)):
        return field(default_factory=lambda: tuple(default), metadata={"spec": spec})
    return field(default=default, metadata={"spec": spec})


def range_text(low: float | None, high: float | None, unit: str = "") -> str:
    """``low`` and ``high`` as words: "0.0 to 60.0 deg", "at least 0.0 Hz", "at most 1.0"."""
    if low is not None and high is not None:
        text = f"{low!r} to {high!r}"
    elif low is not None:
        text = f"at least {low!r}"
    elif high is not None:
        text = f"at most {high!r}"
    else:
        text = "any finite number"
    return f"{text} {unit}".rstrip()


def elements_like(scalar: Any, default: Sequence[float], description: str) -> Any:
    """A list field each of whose elements obeys the unit and range of the field ``scalar``.

    ``scalar`` is a :func:`quantity` field declared earlier in the same class body (there its
    name still holds the field), so the bounds are written once.  The range is appended to the
    description: ROS descriptors carry no range for array parameters.
    """
    spec: ParameterSpec = scalar.metadata["spec"]
    return quantity(list(default), f"{description}, each {range_text(spec.low, spec.high)}", spec.unit,
                    spec.low, spec.high)


class ParameterGroup:
    """Mixin for the frozen parameter dataclasses: specs, validation, updates."""

    @classmethod
    def specs(cls) -> list[ParameterSpec]:
        """The specs of all fields, in declaration order."""
        out = []
        for f in dataclasses.fields(cls):  # type: ignore[arg-type]
            spec: ParameterSpec = f.metadata["spec"]
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            out.append(dataclasses.replace(spec, name=f.name, default=default))
        return out

    def problems(self) -> list[str]:
        """Every reason this set of values is invalid (empty when valid)."""
        reasons = []
        for spec in self.specs():
            reason = spec.check(getattr(self, spec.name))
            if reason:
                reasons.append(reason)
        if not reasons:
            reasons.extend(self.cross_field_problems())
        return reasons

    def cross_field_problems(self) -> list[str]:
        """Constraints between fields; overridden where there are any."""
        return []

    def validated(self):
        """Self, or ParameterError naming every problem."""
        reasons = self.problems()
        if reasons:
            raise ParameterError("; ".join(reasons))
        return self

    def updated(self, changes: Mapping[str, Any]):
        """A validated copy with ``changes`` applied; nothing changes if any is invalid.

        Integers given for float fields are accepted and converted (YAML writes ``1`` for 1.0).
        """
        known = {s.name: s for s in self.specs()}
        unknown = sorted(set(changes) - set(known))
        if unknown:
            raise ParameterError(f"unknown parameter(s) {', '.join(unknown)} for "
                                 f"{type(self).__name__}; known: {', '.join(known)}")
        coerced = {}
        for name, value in changes.items():
            kind = known[name].kind
            if kind is float and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            if kind is list and isinstance(value, (list, tuple)):
                value = tuple(float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                              for v in value)
            coerced[name] = value
        return dataclasses.replace(self, **coerced).validated()

    def as_dict(self) -> dict[str, Any]:
        """Field values by name (tuples as lists, for JSON and YAML)."""
        return {k: list(v) if isinstance(v, tuple) else v
                for k, v in dataclasses.asdict(self).items()}


# ---------------------------------------------------------------------------------------
# Plant (Table 2 plus what the paper leaves out)
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PlantParameters(ParameterGroup):
    """Valve-controlled circular actuator, eqs (1)-(8).  Table 2 unless noted."""

    supply_pressure: float = quantity(4.0e6, "Supply pressure P_s (Table 2)", "Pa", 1.0e5, 4.0e7)
    tank_pressure: float = quantity(0.0, "Return line pressure P_t (zero in the paper)", "Pa", 0.0, 1.0e6)
    bulk_modulus: float = quantity(7.45e8, "Effective bulk modulus beta_e (Table 2)", "Pa", 1.0e7, 2.5e9)
    viscous_damping: float = quantity(
        600.0, "Viscous damping B_t of (7); torque B_t R^2 dtheta (Table 2)", "N/(m/s)", 0.0, 1.0e6)
    inertia: float = quantity(0.06, "Inertia J_l of piston rod and links without payload (Table 2)",
                              "kg*m^2", 1.0e-4, 10.0)
    area_1: float = quantity(0.24e-3, "Effective ram area A_1, chamber 1 (Table 2)", "m^2", 1.0e-6, 1.0e-1)
    area_2: float = quantity(0.49e-3, "Effective ram area A_2, chamber 2 (Table 2); ratio eps = A_2/A_1 (2)",
                             "m^2", 1.0e-6, 1.0e-1)
    volume_1: float = quantity(20.93e-6, "Volume V_10 of chamber 1 and its line at theta = 0 (Table 2)",
                               "m^3", 1.0e-7, 1.0e-2)
    volume_2: float = quantity(69.69e-6, "Volume V_20 of chamber 2 and its line at theta = 0 (Table 2)",
                               "m^3", 1.0e-7, 1.0e-2)
    valve_gain: float = quantity(1.26e-4, "Servo amplifier and valve gain K_v of (8), x_v = K_v u (Table 2)",
                                 "m/V", 1.0e-7, 1.0e-1)
    flow_gain: float = quantity(
        0.342, "Flow gain K_q0 of (4) at P_l = 0 (Table 2); sets C_d*w of the orifice law (1)",
        "m^2/s", 1.0e-4, 1.0e2)
    flow_pressure_coefficient: float = quantity(
        4.8e-12, "Flow-pressure coefficient K_c0 of (4) (Table 2); used by the reduced model (9) only: "
        "the orifice law (1) has its own x_v-dependent K_c", "m^3/(Pa*s)", 0.0, 1.0e-8)
    curvature_radius: float = quantity(
        0.0635, "Curvature radius R of the piston rod. Not given by the paper: Table 3's phi_1 and phi_2 "
        "follow from Table 2 only for R = 63-64 mm", "m", 1.0e-3, 1.0)
    oil_density: float = quantity(850.0, "Oil density rho of (1); not in the paper, mineral oil ISO VG 32-46",
                                  "kg/m^3", 500.0, 1500.0)
    internal_leakage: float = quantity(
        2.0e-14, "Internal (cross-piston) leakage coefficient C_i of (5); not in the paper, a tight "
        "seal (the paper calls leakage insignificant): about 2 ml/min at 1.8 MPa", "m^3/(Pa*s)", 0.0, 1.0e-9)
    external_leakage: float = quantity(
        1.0e-15, "External leakage coefficient C_e of (5); not in the paper", "m^3/(Pa*s)", 0.0, 1.0e-9)
    orifice_transition_pressure: float = quantity(
        1.0e4, "Pressure drop below which the square-root orifice law (1) turns smoothly linear "
        "(laminar), keeping its slope finite at zero drop", "Pa", 1.0, 1.0e6)
    valve_limit: float = quantity(10.0, "Valve input saturation |u| <= limit", "V", 0.1, 100.0)
    servo_valve_dynamics: bool = quantity(
        False, "Model the servo valve as second order instead of (8)'s static gain")
    servo_valve_bandwidth_hz: float = quantity(100.0, "Servo valve natural frequency", "Hz", 1.0, 2000.0)
    servo_valve_damping: float = quantity(0.7, "Servo valve damping ratio", "", 0.05, 5.0)
    payload_mass_kg: float = quantity(0.0, "Payload mass m (Case 2 of Sec. IV: 10 kg)", "kg", 0.0, 200.0)
    payload_lever_arm: float = quantity(
        0.2, "Distance l from the joint axis to the payload's centre of mass; not in the paper. "
        "Adds gravity torque m g l sin(theta) and inertia m l^2", "m", 0.0, 2.0)
    gravity: float = quantity(9.81, "Gravitational acceleration", "m/s^2", 0.0, 20.0)
    disturbance_torque: float = quantity(0.0, "Constant external disturbance torque in T_l of (7)", "N*m",
                                         -1000.0, 1000.0)
    disturbance_amplitude: float = quantity(0.0, "Amplitude of a sinusoidal disturbance torque in T_l",
                                            "N*m", 0.0, 1000.0)
    disturbance_frequency_hz: float = quantity(0.0, "Frequency of the sinusoidal disturbance torque", "Hz",
                                               0.0, 500.0)
    coulomb_friction: float = quantity(0.0, "Coulomb friction torque (optional; 0 = off)", "N*m", 0.0, 1000.0)
    static_friction: float = quantity(0.0, "Static (breakaway) friction torque of the Stribeck curve; "
                                      "at most the Coulomb value means no Stribeck hump", "N*m", 0.0, 1000.0)
    stribeck_velocity: float = quantity(0.05, "Stribeck velocity", "rad/s", 1.0e-4, 10.0)
    friction_smoothing_velocity: float = quantity(
        0.01, "Velocity over which friction turns from -F to +F (tanh), for a non-stiff integration",
        "rad/s", 1.0e-4, 1.0)
    end_stop_min: float = quantity(-1.0472, "Lower mechanical end stop", "rad", -1.3, 0.0)
    end_stop_max: float = quantity(1.0472, "Upper mechanical end stop", "rad", 0.0, 1.3)
    end_stop_stiffness: float = quantity(2.0e4, "End-stop contact stiffness", "N*m/rad", 0.0, 1.0e6)
    end_stop_damping: float = quantity(50.0, "End-stop contact damping", "N*m*s/rad", 0.0, 1.0e4)
    initial_angle: float = quantity(0.0, "Joint angle at start (at rest, pressures balanced)", "rad",
                                    -1.0, 1.0, read_only=True)
    substeps: int = quantity(5, "RK4 sub-steps per sample; the command switches on a sub-step boundary",
                             "", 1, 100)

    def cross_field_problems(self) -> list[str]:
        out = []
        if self.tank_pressure >= self.supply_pressure:
            out.append("tank_pressure must be below supply_pressure")
        if not self.end_stop_min < self.initial_angle < self.end_stop_max:
            out.append("initial_angle must lie between end_stop_min and end_stop_max")
        travel_1 = -self.volume_1 / (self.area_1 * self.curvature_radius)
        travel_2 = self.volume_2 / (self.area_2 * self.curvature_radius)
        if self.end_stop_min <= travel_1 * 0.9 or self.end_stop_max >= travel_2 * 0.9:
            out.append(f"end stops must keep both chamber volumes positive: need end_stop_min > "
                       f"{0.9 * travel_1:.3f} rad and end_stop_max < {0.9 * travel_2:.3f} rad")
        return out

    @property
    def area_ratio(self) -> float:
        """epsilon = A_2 / A_1 of (2)."""
        return self.area_2 / self.area_1

    @property
    def discharge_area_gradient(self) -> float:
        """C_d * w of (1), chosen so that K_q of (4) at P_l = 0, x_v > 0 equals K_q0.

        From (4): K_q = C_d w sqrt(2 P_s / (rho (1 + eps^3))) when P_l = 0 and x_v > 0
        (supply relative to tank: P_s - P_t).
        """
        eps = self.area_ratio
        ps = self.supply_pressure - self.tank_pressure
        return self.flow_gain / math.sqrt(2.0 * ps / (self.oil_density * (1.0 + eps ** 3)))

    @property
    def total_inertia(self) -> float:
        """J_l plus the payload's m l^2 (the J_l of (7) in Case 2)."""
        return self.inertia + self.payload_mass_kg * self.payload_lever_arm ** 2


# ---------------------------------------------------------------------------------------
# Loop timing, sensor, filter, reference
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TimingParameters(ParameterGroup):
    """Sampling of the digital loop (Sec. IV-A: 1 ms)."""

    sample_period: float = quantity(1.0e-3, "Sample period of plant, filter and controller", "s",
                                    1.0e-4, 1.0e-1, read_only=True)
    computation_delay: float = quantity(
        2.0e-4, "Time from a sample to the instant its command acts on the valve (lock-step and pure "
        "core; real time uses the measured arrival). Only plant_sim uses it; the filter and the controller "
        "declare it so that one timing.* block fits all three nodes", "s", 0.0, 1.0e-1)

    def cross_field_problems(self) -> list[str]:
        if self.computation_delay >= self.sample_period:
            return ["computation_delay must be shorter than sample_period"]
        return []


@dataclass(frozen=True)
class SensorParameters(ParameterGroup):
    """Angle sensor and A/D converter (Sec. IV-A)."""

    adc_bits: int = quantity(16, "A/D resolution over the sensor range", "bit", 4, 32)
    range_min: float = quantity(-math.pi, "Lowest angle the sensor reads", "rad", -2 * math.pi, 0.0)
    range_max: float = quantity(math.pi, "Highest angle the sensor reads", "rad", 0.0, 2 * math.pi)
    noise_std: float = quantity(5.0e-5, "Standard deviation of white sensor noise before quantization",
                                "rad", 0.0, 0.1)
    seed: int = quantity(1, "Seed of the sensor noise generator", "", 0, 2 ** 31 - 1)

    def cross_field_problems(self) -> list[str]:
        return [] if self.range_min < self.range_max else ["range_min must be below range_max"]


@dataclass(frozen=True)
class FilterParameters(ParameterGroup):
    """The "stable filter and differential" of Sec. III-A giving x1, x2, x3."""

    method: str = quantity("tracking", "tracking: linear third-order tracking filter; levant: robust "
                           "exact differentiator", choices=("tracking", "levant"))
    bandwidth_hz: float = quantity(90.0, "Tracking filter: its three poles at this frequency", "Hz",
                                   0.5, 200.0)
    levant_lipschitz: float = quantity(
        30.0, "Levant differentiator: bound L on the third derivative of the angle", "rad/s^3", 1.0e-3, 1.0e6)
    levant_substeps: int = quantity(10, "Levant differentiator: Euler sub-steps per sample", "", 1, 100)


@dataclass(frozen=True)
class ReferenceParameters(ParameterGroup):
    """Desired joint angle theta_d and its first three derivatives (Assumption 1)."""

    kind: str = quantity("sine", "sine: the paper's 20 deg sin(pi t / 2); step: smooth step; gait: "
                         "hip gait-like periodic; sines: sum of sines", choices=("sine", "step", "gait", "sines"))
    amplitude_deg: float = quantity(20.0, "sine: amplitude", "deg", 0.0, 60.0)
    frequency_hz: float = quantity(0.25, "sine: frequency (pi/2 rad/s is 0.25 Hz)", "Hz", 0.0, 20.0)
    offset_deg: float = quantity(0.0, "Offset added to every trajectory", "deg", -60.0, 60.0)
    step_from_deg: float = quantity(0.0, "step: start angle", "deg", -60.0, 60.0)
    step_to_deg: float = quantity(20.0, "step: end angle", "deg", -60.0, 60.0)
    step_start: float = quantity(1.0, "step: time the step begins", "s", 0.0, 1.0e4)
    step_duration: float = quantity(1.0, "step: rise time (7th-order polynomial, smooth to jerk)", "s",
                                    1.0e-3, 1.0e3)
    gait_period: float = quantity(1.2, "gait: stride period", "s", 0.2, 10.0)
    gait_scale: float = quantity(1.0, "gait: scale of the hip flexion curve (1 = about -10..+25 deg)", "",
                                 0.0, 2.0)
    sines_amplitudes_deg: list = elements_like(amplitude_deg, [10.0, 5.0], "sines: amplitudes")
    sines_frequencies_hz: list = elements_like(frequency_hz, [0.2, 0.7], "sines: frequencies")
    sines_phases: list = quantity([0.0, 0.0], "sines: phases", "rad")

    def cross_field_problems(self) -> list[str]:
        n = {len(self.sines_amplitudes_deg), len(self.sines_frequencies_hz), len(self.sines_phases)}
        if len(n) != 1:
            return ["sines_amplitudes_deg, sines_frequencies_hz and sines_phases must have equal length"]
        return []


# ---------------------------------------------------------------------------------------
# Controllers
# ---------------------------------------------------------------------------------------
def _proportional_gain(default: float) -> float:
    return quantity(default, "Proportional gain k_s of the approaching term (15)", "V*s^2/rad", 0.0, 1.0)


def redefault(base: type, name: str, default: Any) -> Any:
    """The field ``name`` of ``base`` with another default (a subclass's own tuning)."""
    spec = next(f.metadata["spec"] for f in dataclasses.fields(base) if f.name == name)
    return field(default=default, metadata={"spec": spec})


@dataclass(frozen=True)
class SlidingModeParameters(ParameterGroup):
    """Sliding surface (11), boundary layer (24) and the model parameters phi of (14)."""

    c1: float = quantity(37000.0, "Sliding surface (11) coefficient c_1", "1/s^2", 0.0, 1.0e7)
    c2: float = quantity(105.0, "Sliding surface (11) coefficient c_2", "1/s", 0.0, 1.0e5)
    switching_gain: float = quantity(2.5e-3, "Switching gain eta_s of (15); must exceed the bound D of d_t",
                                     "V", 0.0, 10.0)
    boundary_layer: float = quantity(34.0, "Boundary layer thickness sigma of (24); 0 gives sgn(s) of (15)",
                                     "rad/s^2", 0.0, 1.0e6)
    phi_1_initial: float = quantity(1.1e-6, "phi_1 of (9) used by (14) (the estimate at start when "
                                    "adaptive; Table 3: 1.1e-6)", "V*s^3/rad", 0.0, 1.0)
    phi_2_initial: float = quantity(0.30, "phi_2 of (9) used by (14) (the estimate at start when adaptive; "
                                    "Table 3: 0.37)", "V*s/rad", 0.0, 100.0)
    phi_3_initial: float = quantity(4.8e-4, "phi_3 of (9) used by (14) (the estimate at start when adaptive); "
                                    "Table 2 implies 4.8e-4, Table 3 prints 9.6e-3", "V*s^2/rad", 0.0, 10.0)


@dataclass(frozen=True)
class SmcParameters(SlidingModeParameters):
    """Exponential-reaching SMC baseline of Sec. IV: (16) with fixed phi and fixed k_s.

    Tuned on its own: with AFSMC's c1, c2 and a fixed k_s it reaches 1.7 deg with 10 kg, its
    fixed phi_1 being then 8 times too small.
    """

    c1: float = redefault(SlidingModeParameters, "c1", 2.0e4)
    c2: float = redefault(SlidingModeParameters, "c2", 150.0)
    proportional_gain: float = _proportional_gain(1.0e-3)


@dataclass(frozen=True)
class AdaptiveParameters(SlidingModeParameters):
    """Adaptation law (19) with projection (21) onto [phi_min, phi_max] (Assumption 2)."""

    gamma_1: float = quantity(1.0e-11, "Adaptation rate gamma_1 of (19)", "", 0.0, 1.0)
    gamma_2: float = quantity(3.0e-5, "Adaptation rate gamma_2 of (19)", "", 0.0, 1.0)
    gamma_3: float = quantity(2.3e-11, "Adaptation rate gamma_3 of (19)", "", 0.0, 1.0)
    phi_1_min: float = quantity(1.1e-7, "Projection (21) lower bound of phi_1", "V*s^3/rad", 0.0, 1.0)
    phi_1_max: float = quantity(1.1e-5, "Projection (21) upper bound of phi_1", "V*s^3/rad", 0.0, 1.0)
    phi_2_min: float = quantity(3.7e-2, "Projection (21) lower bound of phi_2", "V*s/rad", 0.0, 100.0)
    phi_2_max: float = quantity(3.7, "Projection (21) upper bound of phi_2", "V*s/rad", 0.0, 100.0)
    phi_3_min: float = quantity(4.8e-5, "Projection (21) lower bound of phi_3", "V*s^2/rad", 0.0, 10.0)
    phi_3_max: float = quantity(9.6e-4, "Projection (21) upper bound of phi_3", "V*s^2/rad", 0.0, 10.0)
    adaptation_dead_zone: float = quantity(
        100.0, "Adapt on s_delta = s - delta sat(s/delta) instead of s (Slotine's boundary-layer dead zone): "
        "sensor noise in e3 enters both s and the phi_1 regressor, so (19) on s alone drifts phi_hat "
        "(bias ~ c2 <e3 noise^2>); 0 gives the paper's law exactly", "rad/s^2", 0.0, 1.0e6)

    def cross_field_problems(self) -> list[str]:
        out = []
        for i in (1, 2, 3):
            lo, x0, hi = (getattr(self, f"phi_{i}_{k}") for k in ("min", "initial", "max"))
            if not lo <= hi:
                out.append(f"phi_{i}_min ({lo:g}) must not exceed phi_{i}_max ({hi:g})")
            elif not lo <= x0 <= hi:
                out.append(f"phi_{i}_initial ({x0:g}) must lie in [phi_{i}_min, phi_{i}_max] = "
                           f"[{lo:g}, {hi:g}] (projection (21) needs it)")
        return out


@dataclass(frozen=True)
class AsmcParameters(AdaptiveParameters):
    """ASMC (16): adaptive law (19)/(21), fixed k_s, sat(s/sigma) of (24)."""

    proportional_gain: float = _proportional_gain(6.0e-4)


@dataclass(frozen=True)
class AfsmcParameters(AdaptiveParameters):
    """AFSMC (25): adaptive law plus the fuzzy proportional gain k_fs of (22), Table 1."""

    sliding_surface_scale: float = quantity(
        150.0, "s that maps to 1 on the normalized fuzzy input axis (Fig. 3)", "rad/s^2", 1.0e-9, 1.0e9)
    sliding_rate_scale: float = quantity(
        3.0e4, "ds/dt that maps to 1 on the normalized fuzzy input axis (Fig. 3)", "rad/s^3", 1.0e-9, 1.0e12)
    gain_min: float = quantity(3.5e-4, "k_fs for the output singleton ZO (Fig. 4: normalized 0)",
                               "V*s^2/rad", 0.0, 1.0)
    gain_max: float = quantity(8.6e-4, "k_fs for the output singleton VB (Fig. 4: normalized 1)",
                               "V*s^2/rad", 0.0, 1.0)
    sliding_rate_time_constant: float = quantity(
        2.0e-3, "Low-pass time constant on the backward difference giving ds/dt", "s", 0.0, 1.0)

    def cross_field_problems(self) -> list[str]:
        out = super().cross_field_problems()
        if self.gain_min > self.gain_max:
            out.append(f"gain_min ({self.gain_min:g}) must not exceed gain_max ({self.gain_max:g})")
        return out


@dataclass(frozen=True)
class PidParameters(ParameterGroup):
    """PID baseline of Sec. IV on e = theta_d - x1.

    Tuned default: the plant is close to an integrator (velocity ~ u / phi_2), so PI already makes
    the loop type 2; derivative action only amplified sensor noise.  The paper's gains are in
    config/paper_gains.yaml.
    """

    kp: float = quantity(6.0, "Proportional gain", "V/rad", 0.0, 1.0e5)
    ki: float = quantity(1000.0, "Integral gain", "V/(rad*s)", 0.0, 1.0e6)
    kd: float = quantity(0.0, "Derivative gain", "V*s/rad", 0.0, 1.0e3)
    derivative_time_constant: float = quantity(2.0e-3, "First-order filter on the derivative term", "s",
                                               0.0, 1.0)
    output_limit: float = quantity(10.0, "Output clamp; the integrator stops while clamped (anti-windup)",
                                   "V", 0.0, 100.0)


CONTROLLER_LAWS = ("afsmc", "asmc", "smc", "pid")


DEFAULT_JOINT_NAME = "hip_joint"


def _joint_name() -> str:
    return quantity(DEFAULT_JOINT_NAME, "Joint name in the JointState messages (measured_joint_states, "
                    "joint_states, reference); messages without this joint are dropped")


def _spec_of(group: type, name: str) -> ParameterSpec:
    return next(s for s in group.specs() if s.name == name)


def _diagnostics_period() -> float:
    return quantity(1.0, "Period of the node's report on /diagnostics (diagnostic_msgs/DiagnosticArray: loop rate, "
                    "missed deadlines, rejected inputs by reason, watchdog state); 0 = no report", "s",
                    0.0, 3600.0, read_only=True)


def _realtime_priority() -> int:
    return quantity(0, "Real-time scheduling of the node's process: SCHED_FIFO at this priority for all its threads "
                    "(the 1 kHz timers, the executor, DDS), applied at start-up; 0 = the normal scheduler. Needs "
                    "CAP_SYS_NICE or an rtprio limit (limits.conf); if refused, a warning and normal scheduling",
                    "", 0, 99, read_only=True)


#: Filter and controller: the longest run of missed samples bridged before re-initialising.
DEFAULT_MAX_MISSED_SAMPLES = 5


def _max_missed_samples(bridged: str, jump: str, restart: str) -> int:
    return quantity(
        DEFAULT_MAX_MISSED_SAMPLES, f"Stamp checks of the input: a stamp up to this many missed samples after the "
        f"last accepted one is a gap that {bridged}; a longer jump {jump}; a stamp repeating the last (within half "
        "a sample period) or earlier than it is dropped, unless more than this many consecutive messages are "
        f"earlier (the source restarted: {restart})", "samples", 1, 1000)


@dataclass(frozen=True)
class PlantNodeParameters(ParameterGroup):
    """plant_sim's own parameters (declared without prefix; the pure core ignores them)."""

    joint_name: str = _joint_name()
    lockstep: bool = quantity(
        False, "Lock-step simulated time: advance one sample only when the command answering the last one "
        "has arrived, apply it at sample time + timing.computation_delay and publish /clock (the other nodes "
        "then use use_sim_time). false: wall-clock timer, command applied from its measured arrival",
        read_only=True)
    lockstep_timeout: float = quantity(
        1.0, "Lock-step: wall time to wait for the command answering a sample before proceeding with the "
        "valve at null (each timeout is counted and logged)", "s", 1.0e-3, 3600.0)
    clock_period: float = quantity(
        0.01, "Lock-step: simulated time between two /clock messages, rounded to whole samples (up to "
        "timing.sample_period: every sample). Each /clock costs every use_sim_time node a message and a "
        "Python callback, which at every sample slows the lock-step graph markedly (benchmarks/"
        "bench_graph.py prints both); the nodes' now() steps by this much, the loop itself runs on the "
        "message stamps", "s", 0.0, 1.0)
    diagnostics_period: float = _diagnostics_period()
    invalid_command_policy: str = quantity(
        "hold", "What a non-finite valve command (NaN, +-inf) is replaced by: hold = the last valid command, "
        "null = 0 V; either way it is counted and does not feed the command watchdog, so a stream of them "
        "nulls the valve after command_timeout", choices=("hold", "null"))
    command_timeout: float = quantity(
        0.01, "Real time: with no valid valve command for this long the valve goes to null (0 V) until "
        "commands return (counted, reported on /diagnostics); checked on a thread of its own, not the "
        "executor's", "s", 1.0e-3, 60.0)
    command_resume_samples: int = quantity(
        3, "Real time: after the command watchdog tripped, the valve stays at null until valid commands have "
        "answered this many consecutive samples, so that a straggler of a dead controller (a command "
        "delivered late, or a burst of queued ones within one sample) does not move it; 1 = the first valid "
        "command resumes", "", 1, 1000)
    multiple_writers_policy: str = quantity(
        "null", "With more than one valve_command writer matched and more than one of them writing: null = "
        "valve at null (0 V) until only one writes (default: the plant cannot tell which writer is the "
        "controller), report = commands obeyed; ERROR on /diagnostics either way", choices=("null", "report"))
    realtime_priority: int = _realtime_priority()


@dataclass(frozen=True)
class FilterNodeParameters(ParameterGroup):
    """angle_filter's own parameters (declared without prefix)."""

    joint_name: str = _joint_name()
    max_missed_samples: int = _max_missed_samples(
        "is bridged (the missed readings interpolated linearly, the estimator advanced once per sample)",
        "re-initialises the estimator", "the estimator is re-initialised")
    position_min: float = quantity(
        -math.pi, "Plausibility check: a reading below this angle is not a joint angle (a faulty sensor or "
        "message) and is dropped (rejected.out_of_range); by default the sensor's own range", "rad",
        -2 * math.pi, 0.0)
    position_max: float = quantity(
        math.pi, "Plausibility check: a reading above this angle is dropped (rejected.out_of_range)", "rad",
        0.0, 2 * math.pi)
    diagnostics_period: float = _diagnostics_period()
    realtime_priority: int = _realtime_priority()

    def cross_field_problems(self) -> list[str]:
        return [] if self.position_min < self.position_max else ["position_min must be below position_max"]


_VALVE_LIMIT = _spec_of(PlantParameters, "valve_limit")


@dataclass(frozen=True)
class ControllerNodeParameters(ParameterGroup):
    """controller's own parameters (declared without prefix): the law, the output clamp, the watchdog."""

    law: str = quantity("afsmc", "Control law: afsmc (25), asmc (16), smc (exponential reaching), pid",
                        choices=CONTROLLER_LAWS)
    joint_name: str = _joint_name()
    valve_limit: float = quantity(
        _VALVE_LIMIT.default, "Output clamp |u| <= valve_limit of the published command; set it to the "
        "plant's plant.valve_limit", _VALVE_LIMIT.unit, _VALVE_LIMIT.low, _VALVE_LIMIT.high)
    estimate_timeout: float = quantity(
        0.005, "Watchdog: with no valid joint_states for this long the controller publishes 0 V on "
        "valve_command (again every half timeout; the check timer restarts at every estimate, so it only runs "
        "once they stop) until estimates return, then resumes with the law's "
        "sample-to-sample memory cleared (phi_hat kept). Measured on the steady clock, or on sim time when "
        "use_sim_time is true at start-up (lock-step: never trips while the plant waits for commands)", "s",
        1.0e-3, 60.0, read_only=True)
    resume_ramp_time: float = quantity(
        0.05, "Re-engagement after the estimate watchdog tripped: the published command is the law's output "
        "scaled from 0 to 1 linearly over this time (estimate stamps) from the first estimate back, so that a "
        "tracking error grown during the outage is not answered by a step; 0 = no ramp", "s", 0.0, 5.0)
    max_missed_samples: int = _max_missed_samples(
        "the law treats as consecutive samples (the reference still follows the stamp)",
        "first clears the law's sample-to-sample memory (phi_hat kept)",
        "the reference restarts from that stamp and the law is reset, phi_hat included")
    diagnostics_period: float = _diagnostics_period()
    realtime_priority: int = _realtime_priority()


# The parameter groups each node declares, by ROS parameter prefix ("" = no prefix).
# ROS nodes, parameter files and the pure-core engine all read this one table.
NODE_PARAMETER_GROUPS: dict[str, dict[str, type[ParameterGroup]]] = {
    "plant_sim": {"": PlantNodeParameters, "timing": TimingParameters, "plant": PlantParameters,
                  "sensor": SensorParameters},
    "angle_filter": {"": FilterNodeParameters, "timing": TimingParameters, "filter": FilterParameters},
    "controller": {"": ControllerNodeParameters, "timing": TimingParameters, "reference": ReferenceParameters,
                   "afsmc": AfsmcParameters, "asmc": AsmcParameters, "smc": SmcParameters,
                   "pid": PidParameters},
}
