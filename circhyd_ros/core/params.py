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


#: The longest list parameter accepted (a reference of more terms is not a joint trajectory).
MAX_LIST_LENGTH = 64
#: The reference's peak |theta_d| must stay this far inside the default end stops.
REFERENCE_END_STOP_MARGIN_DEG = 5.0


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

    def coerce(self, value: Any) -> Any:
        """The int-for-double policy, the one place it is written: an integer given for a double
        (YAML writes ``1`` for 1.0, ``ros2 param set ... 1``) becomes a double, and so do the
        integers of a sequence (a list, a tuple, rclpy's array: it becomes a tuple); anything
        else is returned unchanged for :meth:`check` to judge."""
        kind = self.kind
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            return float(value)
        if kind is list and not isinstance(value, (str, bytes)) and hasattr(value, "__iter__"):
            return tuple(float(v) if isinstance(v, int) and not isinstance(v, bool) else v for v in value)
        return value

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
            if len(value) > MAX_LIST_LENGTH:
                return f"{self.name} must hold at most {MAX_LIST_LENGTH} elements (got {len(value)})"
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


def redefault(base: type, name: str, default: Any = dataclasses.MISSING) -> Any:
    """The field ``name`` of ``base`` (its spec, so one declaration), with another default if given
    (a subclass's own tuning) or ``base``'s own."""
    f = next(f for f in dataclasses.fields(base) if f.name == name)
    if default is dataclasses.MISSING:
        default = f.default
    return field(default=default, metadata={"spec": f.metadata["spec"]})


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
        """A validated copy with ``changes`` applied (coerced by :meth:`ParameterSpec.coerce`);
        nothing changes if any is invalid."""
        known = {s.name: s for s in self.specs()}
        unknown = sorted(set(changes) - set(known))
        if unknown:
            raise ParameterError(f"unknown parameter(s) {', '.join(unknown)} for "
                                 f"{type(self).__name__}; known: {', '.join(known)}")
        coerced = {name: known[name].coerce(value) for name, value in changes.items()}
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
    def no_load_velocity(self) -> float:
        """|dtheta/dt| at full valve (valve_limit) and no load, from (4)/(5): K_q0 K_v u_max / (A_1 R), rad/s."""
        return self.flow_gain * self.valve_gain * self.valve_limit / (self.area_1 * self.curvature_radius)

    @property
    def stall_acceleration(self) -> float:
        """|d2theta/dt2| with the full supply pressure on A_1 and no payload: P_s A_1 R / J_l, rad/s^2."""
        return self.supply_pressure * self.area_1 * self.curvature_radius / self.inertia

    @property
    def total_inertia(self) -> float:
        """J_l plus the payload's m l^2 (the J_l of (7) in Case 2)."""
        return self.inertia + self.payload_mass_kg * self.payload_lever_arm ** 2


@dataclass(frozen=True)
class ValveLimitParameters(ParameterGroup):
    """The share of ``plant.*`` the controller declares (as ``plant.valve_limit``): one valve, one
    limit, declared once in :class:`PlantParameters`."""

    valve_limit: float = redefault(PlantParameters, "valve_limit")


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
        "core; real time uses the measured arrival). Only the plant uses it; the filter and the controller "
        "declare it too, so that one timing.* block fits every node", "s", 0.0, 1.0e-1)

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
    rejoin_time: float = quantity(
        0.5, "Rejoin: when the controller starts, or resumes after a fault, with its estimate more than "
        "rejoin_threshold_deg off the reference, the reference it tracks (and publishes) starts at the "
        "estimated angle and blends into theta_d over this time (the offset a 7th-order smooth step, "
        "C3), or longer as rejoin_velocity requires; 0 = off (the joint is pulled back at once)",
        "s", 0.0, 10.0)
    rejoin_velocity: float = quantity(
        1.0, "Rejoin: the blend is stretched so that the angle offset fades at most at this speed",
        "rad/s", 0.01, 100.0)
    rejoin_threshold_deg: float = quantity(
        1.0, "Rejoin: an estimate within this of theta_d is joined directly (no blend)", "deg", 0.0, 60.0)

    def cross_field_problems(self) -> list[str]:
        n = {len(self.sines_amplitudes_deg), len(self.sines_frequencies_hz), len(self.sines_phases)}
        if len(n) != 1:
            return ["sines_amplitudes_deg, sines_frequencies_hz and sines_phases must have equal length"]
        from .reference import peak_angle_bound_deg       # reference.py imports this module
        stops = PlantParameters()
        limit = min(-stops.end_stop_min, stops.end_stop_max) * 180.0 / math.pi - REFERENCE_END_STOP_MARGIN_DEG
        peak = peak_angle_bound_deg(self)
        if peak > limit:
            return [f"the {self.kind} reference reaches {peak:.4g} deg (|offset_deg| plus its peak): it must stay "
                    f"within the end stops minus {REFERENCE_END_STOP_MARGIN_DEG:g} deg, {limit:.4g} deg"]
        return []
