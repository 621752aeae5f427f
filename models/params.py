"""The robot's parameters: typed, validated dataclasses read from `robot.toml` and the URDF."""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pegbot.models.exceptions import ModelFileError, ParameterError
from pegbot.models.task import TaskSpec
from pegbot.models.toml_table import FieldError, Table, param, read_dataclass, read_toml
from pegbot.models.urdf_files import check_urdf_files

DATA_DIR = Path(__file__).resolve().parent / "data"  # the world's files: the board, the ChArUco board
# the packaged robots, a folder each: its robot.toml, URDFs and whatever they name
ROBOTS_DIR = Path(__file__).resolve().parent / "robots"
PACKAGED_ROBOT = "tracked4r"  # the default robot: four MG996R on a PCA9685, tracks, a D435i
DEFAULT_PARAMS_FILE = ROBOTS_DIR / PACKAGED_ROBOT / "robot.toml"
N_JOINTS = 4
# no part of a small mobile manipulator is a metre long: a larger length is in millimetres
MAX_PART_M = 1.0


@dataclass(frozen=True)
class DHParameters:
    """Standard (distal) DH table: row i = (alpha_i rad, a_i m, d_i m); theta_i is joint i.
    a_1 may be positive: a shoulder axis ahead of the yaw axis."""

    alpha: tuple[float, ...] = param("rad", n=N_JOINTS)
    a: tuple[float, ...] = param("m", n=N_JOINTS, max_abs=MAX_PART_M)
    d: tuple[float, ...] = param("m", n=N_JOINTS, max_abs=MAX_PART_M)

    def __post_init__(self):
        """The analytic kinematics need a yaw joint then three parallel pitch joints."""
        if not math.isclose(self.alpha[0], math.pi / 2, abs_tol=1e-12):
            raise FieldError("alpha", f"alpha_1 must be pi/2 (yaw then pitch), got {self.alpha[0]}")
        if any(abs(x) > 1e-12 for x in self.alpha[1:]) or any(abs(x) > 1e-12 for x in self.d[1:]):
            raise FieldError("", "joints 2-4 must be parallel: alpha_2..4 = 0 and d_2..4 = 0")
        if self.a[0] < 0.0 or any(x <= 0.0 for x in self.a[1:]):
            raise FieldError("a", f"need a_1 >= 0 and a_2..4 > 0 (m), got {list(self.a)}")

    @property
    def l1(self) -> float:
        """Height of the shoulder axis above B (m)."""
        return self.d[0]

    @property
    def l0(self) -> float:
        """How far ahead of the yaw axis the shoulder axis lies (m; the SO-101's 30 mm, 0 on
        an arm whose shoulder axis crosses the yaw axis)."""
        return self.a[0]

    @property
    def l2(self) -> float:
        return self.a[1]

    @property
    def l3(self) -> float:
        return self.a[2]

    @property
    def l4(self) -> float:
        return self.a[3]


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits read from the URDF: position (rad), velocity (rad/s), effort (N m)."""

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray

    def contains(self, q: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """True where every joint of `q` (..., 4) lies inside [lower, upper] within `tol` rad."""
        q = np.asarray(q, dtype=float)
        return np.all((q >= self.lower - tol) & (q <= self.upper + tol), axis=-1)

    def margin(self, q: np.ndarray) -> np.ndarray:
        """Smallest distance (rad) of any joint of `q` (..., 4) to its limits; < 0 outside."""
        q = np.asarray(q, dtype=float)
        return np.min(np.minimum(q - self.lower, self.upper - q), axis=-1)


@dataclass(frozen=True)
class ServoSpec:
    """The arm's servos' figures: torque and speed against supply voltage, the usable
    shares, their own position loop and play (a hobby servo's or a bus servo's)."""

    model: str = param()
    voltages_v: tuple[float, ...] = param("V", positive=True)
    stall_torque_nm: tuple[float, ...] = param("N m", positive=True)
    no_load_speed_rad_s: tuple[float, ...] = param("rad/s", positive=True)
    supply_voltage_v: float = param("V", positive=True)
    usable_torque_fraction: float = param(positive=True)
    usable_speed_fraction: float = param(positive=True)
    acceleration_limit_rad_s2: float = param("rad/s^2", positive=True)
    mass_kg: float = param("kg", positive=True)
    stiffness_nm_per_rad: float = param("N m/rad", positive=True)
    damping_nms_per_rad: float = param("N m s/rad", positive=True)
    backlash_hold_nm: float = param("N m", positive=True)
    play_rad: float = param("rad")
    step_jolt_m: float = param("m")
    # a PWM servo's dead band (us of pulse width it ignores); a bus servo's is in [bus]
    dead_band_us: float = param("us", default=0.0)

    def __post_init__(self):
        n = len(self.voltages_v)
        if n < 1 or len(self.stall_torque_nm) != n or len(self.no_load_speed_rad_s) != n:
            raise FieldError(
                "voltages_v", "voltages_v, stall_torque_nm and no_load_speed_rad_s need equal lengths"
            )
        if list(self.voltages_v) != sorted(self.voltages_v):
            raise FieldError("voltages_v", f"must be increasing, got {list(self.voltages_v)}")
        if not 0.0 <= self.step_jolt_m < 0.01:
            raise FieldError("step_jolt_m", f"must be in [0, 0.01) m, got {self.step_jolt_m}")
        if not 0.0 <= self.play_rad < 0.2:
            raise FieldError("play_rad", f"must be in [0, 0.2) rad, got {self.play_rad}")
        for name in ("usable_torque_fraction", "usable_speed_fraction"):
            if getattr(self, name) > 1.0:
                raise FieldError(name, f"must be in (0, 1], got {getattr(self, name)}")
        try:
            self.stall_torque()
        except ValueError as e:
            raise FieldError("supply_voltage_v", str(e)) from None

    def _interp(self, values: tuple[float, ...], voltage_v: float | None) -> float:
        v = self.supply_voltage_v if voltage_v is None else float(voltage_v)
        lo, hi = min(self.voltages_v), max(self.voltages_v)
        if not (lo <= v <= hi):
            raise ValueError(
                f"supply voltage {v} V is outside the {self.model}'s datasheet range "
                f"[{lo}, {hi}] V; set servo.supply_voltage_v inside it"
            )
        return float(np.interp(v, self.voltages_v, values))

    def stall_torque(self, voltage_v: float | None = None) -> float:
        """Stall torque (N m) at `voltage_v` (V; default: the supply voltage)."""
        return self._interp(self.stall_torque_nm, voltage_v)

    def no_load_speed(self, voltage_v: float | None = None) -> float:
        """No-load speed (rad/s) at `voltage_v` (V; default: the supply voltage)."""
        return self._interp(self.no_load_speed_rad_s, voltage_v)

    def torque_limit(self, voltage_v: float | None = None) -> float:
        """Torque a plan may use (N m): the usable fraction of the stall torque."""
        return self.usable_torque_fraction * self.stall_torque(voltage_v)

    def speed_limit(self, voltage_v: float | None = None) -> float:
        """Speed a plan may use (rad/s): the usable fraction of the no-load speed."""
        return self.usable_speed_fraction * self.no_load_speed(voltage_v)


@dataclass(frozen=True)
class MotorSpec:
    """The track motors seen from the car: top speed (m/s), dead zone (m/s), lag while driven
    (s) and when the drive is cut (s), PWM, and the firmware's watchdog (s without a valid
    command before it cuts the drive)."""

    max_speed_m_s: float = param("m/s", positive=True)
    dead_zone_m_s: float = param("m/s")
    time_constant_s: float = param("s", positive=True)
    coast_time_constant_s: float = param("s", positive=True)
    pwm_max: int = param()
    pwm_dead_zone: int = param()
    watchdog_s: float = param("s", positive=True)

    def __post_init__(self):
        if not 0 <= self.dead_zone_m_s < self.max_speed_m_s:
            raise FieldError("dead_zone_m_s", f"must be in [0, max_speed_m_s), got {self.dead_zone_m_s}")
        if not 0 <= self.pwm_dead_zone < self.pwm_max <= 255:
            raise FieldError("pwm_dead_zone", "need 0 <= pwm_dead_zone < pwm_max <= 255")

    def speed_to_pwm(self, v_m_s: float) -> tuple[int, int]:
        """Signed speed (m/s) -> (PWM duty 0..pwm_max, direction +1 ahead / -1 back), clamped;
        speeds inside the dead zone give 0, others map linearly onto [pwm_dead_zone, pwm_max]."""
        v = max(-self.max_speed_m_s, min(self.max_speed_m_s, float(v_m_s)))
        if abs(v) < self.dead_zone_m_s:
            return 0, 1
        span = (abs(v) - self.dead_zone_m_s) / (self.max_speed_m_s - self.dead_zone_m_s)
        duty = int(round(self.pwm_dead_zone + span * (self.pwm_max - self.pwm_dead_zone)))
        return min(duty, self.pwm_max), (1 if v > 0 else -1)

    def pwm_to_speed(self, pwm: float) -> float:
        """Signed PWM duty (as the L298N sees it: -255..255) -> the speed (m/s) the tracks
        settle at: 0 below pwm_dead_zone (the motors do not turn), then linear up to
        max_speed_m_s at pwm_max, the inverse of `speed_to_pwm` on its range."""
        d = min(abs(float(pwm)), float(self.pwm_max))
        if d < self.pwm_dead_zone or d == 0:
            return 0.0
        span = (d - self.pwm_dead_zone) / (self.pwm_max - self.pwm_dead_zone)
        v = self.dead_zone_m_s + span * (self.max_speed_m_s - self.dead_zone_m_s)
        return v if pwm > 0 else -v


@dataclass(frozen=True)
class BaseControlSpec:
    """Base alignment: gain (1/s), dead band (m), speeds (m/s), lost-target timeout (s)."""

    gain_per_s: float = param("1/s", positive=True)
    dead_band_m: float = param("m", positive=True)
    max_speed_m_s: float = param("m/s", positive=True)
    min_speed_m_s: float = param("m/s")
    search_speed_m_s: float = param("m/s", positive=True)
    lost_timeout_s: float = param("s", positive=True)
    # a holonomic base's sideways goal: the hole's mouth this far from the arm's yaw axis
    # once aligned (m), where its arm inserts best; 0: the base drives only along its path
    hole_distance_m: float = param("m", default=0.0, max_abs=MAX_PART_M)

    def __post_init__(self):
        if not 0 <= self.min_speed_m_s <= self.max_speed_m_s:
            raise FieldError("min_speed_m_s", "must be in [0, max_speed_m_s]")
        if self.hole_distance_m < 0:
            raise FieldError("hole_distance_m", f"must be >= 0 m, got {self.hole_distance_m}")


# the PCA9685's counter (12 bits), its clock (internal 25 MHz, an external one up to 50 MHz)
# and the range of its PRE_SCALE register (datasheet 7.3.5)
PCA9685_STEPS = 4096
PCA9685_OSCILLATOR_HZ = (1.0e6, 50.0e6)
PCA9685_PRESCALE = (3, 255)


@dataclass(frozen=True)
class PCA9685Spec:
    """PCA9685 PWM board: internal oscillator (Hz), steps per period, frame rate (Hz)."""

    oscillator_hz: float = param("Hz", positive=True)
    steps: int = param(choices=(PCA9685_STEPS,))
    frame_hz: float = param("Hz", positive=True)
    i2c_address: int = param(choices=tuple(range(0x08, 0x78)))

    def __post_init__(self):
        low, high = PCA9685_OSCILLATOR_HZ
        if not low <= self.oscillator_hz <= high:
            raise FieldError(
                "oscillator_hz",
                f"{self.oscillator_hz:g} Hz: the PCA9685 runs on {low:g} to {high:g} Hz (Hz?)",
            )
        if not PCA9685_PRESCALE[0] <= self.prescale <= PCA9685_PRESCALE[1]:
            raise FieldError(
                "frame_hz",
                f"{self.frame_hz:g} Hz needs a prescale of {self.prescale}, outside the chip's "
                f"{PCA9685_PRESCALE[0]} to {PCA9685_PRESCALE[1]} (servos run at 50 Hz)",
            )

    @property
    def prescale(self) -> int:
        """PRE_SCALE register value: round(osc / (steps * f)) - 1 (121 at 50 Hz)."""
        return round(self.oscillator_hz / (self.steps * self.frame_hz)) - 1

    @property
    def actual_frame_hz(self) -> float:
        """Frame rate (Hz) that the quantised prescale really gives."""
        return self.oscillator_hz / (self.steps * (self.prescale + 1))

    @property
    def tick_s(self) -> float:
        """Duration of one PWM step (s): 4.88 us at 50 Hz."""
        return 1.0 / (self.actual_frame_hz * self.steps)


@dataclass(frozen=True)
class BusSpec:
    """A half-duplex serial bus of servos with their own encoders (Feetech STS3215 and
    kin): its baud rate (bit/s), each encoder's steps in a turn, how often the host sends
    the arm's goal positions (Hz), a read's and a write's latency (s), and the steps of
    error a servo's position loop ignores (its dead band)."""

    model: str = param()
    baud: int = param("bit/s", positive=True)
    steps_per_turn: int = param("steps", positive=True)
    command_rate_hz: float = param("Hz", positive=True)
    read_latency_s: float = param("s")
    write_latency_s: float = param("s")
    dead_band_steps: int = param("steps")

    def __post_init__(self):
        if self.steps_per_turn < 16:
            raise FieldError("steps_per_turn", f"must be at least 16, got {self.steps_per_turn}")
        if not 0 <= self.dead_band_steps < self.steps_per_turn // 16:
            top = self.steps_per_turn // 16
            raise FieldError("dead_band_steps", f"must be in [0, {top}), got {self.dead_band_steps}")
        for name in ("read_latency_s", "write_latency_s"):
            if not 0.0 <= getattr(self, name) < 0.1:
                raise FieldError(name, f"must be in [0, 0.1) s, got {getattr(self, name)}")

    @property
    def rad_per_step(self) -> float:
        """One encoder step (rad)."""
        return 2.0 * math.pi / self.steps_per_turn


@dataclass(frozen=True)
class BusServoCalibration:
    """One bus servo (`[servos.JOINT]` with `id`): its ID on the bus, the encoder step at the
    joint's zero (fractional: the calibration's), the direction (+1: steps grow with the
    joint's angle) and the whole steps it may be sent, step_min to step_max (its
    calibrated range, inside the encoder's 0 to steps_per_turn - 1)."""

    joint: str
    steps_per_turn: int
    id: int = param(choices=tuple(range(0, 254)))
    zero_step: float = param("steps")
    direction: int = param(choices=(-1, 1))
    step_min: int = param("steps")
    step_max: int = param("steps")

    def __post_init__(self):
        if not 0 <= self.step_min < self.step_max <= self.steps_per_turn - 1:
            raise FieldError(
                "step_min",
                f"need 0 <= step_min < step_max <= {self.steps_per_turn - 1} (the encoder's steps), got "
                f"{self.step_min} and {self.step_max}",
            )

    @property
    def channel(self) -> int:
        """The servo's address: its ID on the bus."""
        return self.id

    @property
    def steps_per_rad(self) -> float:
        """Signed encoder steps per rad of the joint."""
        return self.direction * self.steps_per_turn / (2.0 * math.pi)

    def step_to_joint(self, step):
        """The joint angles (rad) of encoder steps."""
        return (np.asarray(step, dtype=float) - self.zero_step) / self.steps_per_rad

    def reach_rad(self) -> tuple[float, float]:
        """The joint's angles (rad) at step_min and step_max, low first."""
        a, b = (float(self.step_to_joint(x)) for x in (self.step_min, self.step_max))
        return min(a, b), max(a, b)


@dataclass(frozen=True)
class OmniBaseSpec:
    """A holonomic base on omniwheels (LeKiwi's three): the wheels' radius (m), their
    distance from the base's centre (m), the direction each drives along its rim (rad
    about the base's z from its x: rim speed = cos(a) vx + sin(a) vy + base_radius wz), the
    bus IDs of their servos, the top wheel speed (rad/s) and base speed (m/s) a command may
    ask, and each servo in velocity mode: the unit of its speed register (rad/s), the speed
    below which it does not turn (rad/s) and the lag of its speed (s)."""

    wheel_radius_m: float = param("m", positive=True, max_abs=MAX_PART_M)
    base_radius_m: float = param("m", positive=True, max_abs=MAX_PART_M)
    wheel_angles_rad: tuple[float, ...] = param("rad", n=3)
    wheel_ids: tuple[int, ...] = param(n=3)
    max_wheel_speed_rad_s: float = param("rad/s", positive=True)
    max_speed_m_s: float = param("m/s", positive=True)
    wheel_speed_step_rad_s: float = param("rad/s", positive=True)
    wheel_dead_band_rad_s: float = param("rad/s")
    wheel_time_constant_s: float = param("s", positive=True)

    def __post_init__(self):
        top = self.max_wheel_speed_rad_s * self.wheel_radius_m
        if self.max_speed_m_s > top:
            raise FieldError(
                "max_speed_m_s", f"must not exceed the wheels' top speed ({top:.3g} m/s at the rim)"
            )


# what a hobby servo can be: pulses (us), the gauge's horn angles (rad), its gain (us/rad:
# 90-degree servos ~1270, 180-degree ~640, 270-degree ~420)
PLAUSIBLE_PULSE_US = (300.0, 3000.0)
PLAUSIBLE_HORN_RAD = (-0.5, math.pi + 0.5)
PLAUSIBLE_US_PER_RAD = (200.0, 2000.0)
_TAU = 2.0 * math.pi


def _show(v) -> str:
    return ", ".join(f"{x:g}" for x in np.atleast_1d(v))


def pulse_of_horn(horn, p0, h0, dp, dh):
    """The pulse (us) of a horn angle (rad) on a servo's two-point line: through (h0, p0)
    with slope dp/dh (us/rad). Arrays broadcast (ServoCodec runs it on every joint at once)."""
    return p0 + (horn - h0) * dp / dh


def horn_of_pulse(pulse_us, p0, h0, dp, dh):
    """The horn angle (rad) of a pulse (us) on the line `pulse_of_horn` draws."""
    return h0 + (pulse_us - p0) * dh / dp


@dataclass(frozen=True)
class ServoCalibration:
    """One joint's servo: channel, pulse widths at two horn angles, and its mounting.

    horn angle (rad) = joint_zero_horn_rad + direction * joint angle (rad);
    pulse width is linear in the horn angle through the two measured points.
    """

    joint: str
    channel: int = param(choices=tuple(range(16)))
    pulse_us: tuple[float, ...] = param("us", n=2)
    horn_angle_rad: tuple[float, ...] = param("rad", n=2)
    direction: int = param(choices=(-1, 1))
    joint_zero_horn_rad: float = param("rad")
    pulse_min_us: float = param("us", positive=True)
    pulse_max_us: float = param("us", positive=True)

    def __post_init__(self):
        lo, hi = PLAUSIBLE_PULSE_US
        for name in ("pulse_us", "pulse_min_us", "pulse_max_us"):
            v = getattr(self, name)
            if any(not lo <= x <= hi for x in np.atleast_1d(v)):
                raise FieldError(
                    name,
                    f"{_show(v)} us is no hobby servo's pulse (they take {lo:g}-{hi:g} us): microseconds?",
                )
        for name, (a, b) in (("horn_angle_rad", PLAUSIBLE_HORN_RAD), ("joint_zero_horn_rad", (-_TAU, _TAU))):
            v = getattr(self, name)
            if any(not a <= x <= b for x in np.atleast_1d(v)):
                raise FieldError(name, f"{_show(v)} rad lies outside {a:.3f} to {b:.3f} rad: radians?")
        if self.pulse_us[0] == self.pulse_us[1] or self.horn_angle_rad[0] == self.horn_angle_rad[1]:
            raise FieldError("pulse_us", "the two calibration points must differ in pulse and angle")
        if self.pulse_min_us >= self.pulse_max_us:
            raise FieldError("pulse_min_us", f"must be below pulse_max_us ({self.pulse_max_us})")
        slope = abs(self.us_per_rad)
        if not PLAUSIBLE_US_PER_RAD[0] <= slope <= PLAUSIBLE_US_PER_RAD[1]:
            raise FieldError(
                "pulse_us",
                f"the two points give {slope:.0f} us/rad; a hobby servo takes {PLAUSIBLE_US_PER_RAD[0]:g}-"
                f"{PLAUSIBLE_US_PER_RAD[1]:g} (an MG996R's 2000 us over pi rad: 637); check the "
                "pulses and the horn angles (rad) recorded",
            )

    def reach_rad(self) -> tuple[float, float]:
        """The joint angles (rad, low to high) that the pulse range reaches."""
        a, b = (float(x) for x in self.pulse_us_to_joint(np.array([self.pulse_min_us, self.pulse_max_us])))
        return min(a, b), max(a, b)

    @property
    def us_per_rad(self) -> float:
        """Pulse width change per radian of joint motion (us/rad), signed."""
        (p0, p1), (h0, h1) = self.pulse_us, self.horn_angle_rad
        return self.direction * (p1 - p0) / (h1 - h0)

    def joint_to_pulse_us(self, q_rad: np.ndarray | float) -> np.ndarray:
        """Joint angle (rad) to pulse width (us), clamped to [pulse_min_us, pulse_max_us]."""
        (p0, p1), (h0, h1) = self.pulse_us, self.horn_angle_rad
        horn = self.joint_zero_horn_rad + self.direction * np.asarray(q_rad, dtype=float)
        pulse = pulse_of_horn(horn, p0, h0, p1 - p0, h1 - h0)
        return np.clip(pulse, self.pulse_min_us, self.pulse_max_us)

    def pulse_us_to_joint(self, pulse_us: np.ndarray | float) -> np.ndarray:
        """Pulse width (us) to joint angle (rad)."""
        (p0, p1), (h0, h1) = self.pulse_us, self.horn_angle_rad
        horn = horn_of_pulse(np.asarray(pulse_us, dtype=float), p0, h0, p1 - p0, h1 - h0)
        return (horn - self.joint_zero_horn_rad) / self.direction


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics (px) of the colour stream."""

    width: int = param("px")
    height: int = param("px")
    fx: float = param("px", positive=True)
    fy: float = param("px", positive=True)
    cx: float = param("px")
    cy: float = param("px")

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) px."""
        return self.width, self.height

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def project(self, p_C: np.ndarray) -> np.ndarray:
        """Pinhole projection of points (..., 3) m in the camera frame C (z ahead) to pixels
        (..., 2) px: the one projection every part of pegbot uses."""
        p = np.asarray(p_C, dtype=float)
        return np.stack(
            [self.fx * p[..., 0] / p[..., 2] + self.cx, self.fy * p[..., 1] / p[..., 2] + self.cy], -1
        )


@dataclass(frozen=True)
class DepthStreamSpec:
    """The D435i's depth stream: a stereo pair (left imager = depth origin D, the right one
    `baseline_m` along +x of D) with its own profile (W x H px, frame rate), field of view,
    minimum range per profile ("Min-Z"), sub-pixel matching precision, and where D sits in
    the colour camera's frame C (m)."""

    profile: str = param()
    frame_rate_hz: float = param("Hz", positive=True)
    hfov_rad: float = param("rad", positive=True)
    baseline_m: float = param("m", positive=True, max_abs=MAX_PART_M)
    subpixel: float = param("px", positive=True)
    edge_jump_m: float = param("m", positive=True)
    p_CD: np.ndarray = param("m", n=3, max_abs=MAX_PART_M)
    min_z_m: dict[str, float] = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        if self.profile not in self.min_z_m:
            raise FieldError("profile", f"{self.profile!r} is not one of the profiles {sorted(self.min_z_m)}")
        if not 0 < self.hfov_rad < math.pi:
            raise FieldError("hfov_rad", f"must be in (0, pi), got {self.hfov_rad}")

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) px of the profile in use."""
        w, h = self.profile.split("x")
        return int(w), int(h)

    @property
    def min_z(self) -> float:
        """Minimum range (m) of the profile in use: nearer surfaces give no depth."""
        return self.min_z_m[self.profile]

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """Square-pixel intrinsics of the depth stream, from its horizontal field of view."""
        w, h = self.size
        f = 0.5 * w / math.tan(0.5 * self.hfov_rad)
        return CameraIntrinsics(w, h, f, f, 0.5 * (w - 1), 0.5 * (h - 1))

    def rms_error_m(self, z_m):
        """RMS depth error (m) at range z (m): z^2 * subpixel / (f_px * baseline), in z's
        float precision (float64 for anything else)."""
        z = np.asarray(z_m)
        if not np.issubdtype(z.dtype, np.floating):
            z = z.astype(float)
        return z**2 * (self.subpixel / (self.intrinsics.fx * self.baseline_m))


@dataclass(frozen=True)
class ColorStreamSpec:
    """The colour sensor: rolling shutter (rows read out over `readout_s`), auto-exposure
    (exposure time within [exposure_min_s, exposure_max_s], then analogue gain up to
    gain_max, aiming at a mean grey level of `target_grey`), and the exposure at which the
    simulator's renderer gives its nominal image."""

    readout_s: float = param("s", positive=True)
    exposure_min_s: float = param("s", positive=True)
    exposure_max_s: float = param("s", positive=True)
    gain_max: float = param(positive=True)
    target_grey: float = param("grey level", positive=True)
    nominal_exposure_s: float = param("s", positive=True)

    def __post_init__(self):
        if self.exposure_min_s >= self.exposure_max_s:
            raise FieldError("exposure_min_s", f"must be below exposure_max_s ({self.exposure_max_s})")


@dataclass(frozen=True)
class CameraSpec:
    """The camera: intrinsics, frame rate (Hz), depth range (m), depth unit (m/count), mount
    X_EC; `depth` None for a colour-only camera (a UVC camera: its depth figures 0)."""

    intrinsics: CameraIntrinsics
    depth: DepthStreamSpec | None
    color: ColorStreamSpec
    frame_rate_hz: float = param("Hz", positive=True)
    depth_max_m: float = param("m", positive=True)
    depth_unit_m: float = param("m", positive=True)
    mass_kg: float = param("kg", positive=True)
    R_EC: np.ndarray = param(kind="rotation")
    p_EC: np.ndarray = param("m", n=3, max_abs=MAX_PART_M)
    # the colour stream's lens distortion (OpenCV's k1 k2 p1 p2 k3; 0 for a rectified stream,
    # as the D435i gives it)
    distortion: tuple[float, ...] = param(n=5, default=(0.0, 0.0, 0.0, 0.0, 0.0))

    def __post_init__(self):
        if any(abs(k) > 2.0 for k in self.distortion):
            raise FieldError(
                "distortion", f"{list(self.distortion)}: OpenCV's k1 k2 p1 p2 k3, each within +-2"
            )
        if self.depth is not None and self.depth.min_z >= self.depth_max_m:
            raise FieldError(
                "depth_max_m", f"must be beyond the depth profile's Min-Z ({self.depth.min_z} m)"
            )

    @property
    def depth_min_m(self) -> float:
        """The depth stream's minimum range (m) in the profile in use (0: no depth)."""
        return 0.0 if self.depth is None else self.depth.min_z

    @property
    def X_EC(self) -> np.ndarray:
        """Pose of the camera frame C in the tool frame E (4x4, m)."""
        X = np.eye(4)
        X[:3, :3] = self.R_EC
        X[:3, 3] = self.p_EC
        return X


@dataclass(frozen=True)
class ToolSpec:
    """The peg: tool point in E's x-y plane (m), radius and length (m)."""

    p_ET: tuple[float, ...] = param("m", n=2, max_abs=MAX_PART_M)
    peg_radius_m: float = param("m", positive=True, max_abs=MAX_PART_M)
    peg_length_m: float = param("m", positive=True, max_abs=MAX_PART_M)


@dataclass(frozen=True)
class Parts:
    """The kind of each of the robot's parts (robot.toml's `[parts]`): names that
    `pegbot.robot_io.parts` knows, each supplying its simulated model, its driver and its
    emulator. A robot.toml without `[parts]` has the packaged robot's."""

    actuators: str = "mg996r-pca9685"  # the arm's servos and what drives them
    base: str = "tracks-l298n"  # what moves the car
    camera: str = "d435i"  # the camera on the last link

    ROLES = ("actuators", "base", "camera")

    def items(self) -> list[tuple[str, str]]:
        """(role, kind) of each part."""
        return [(role, getattr(self, role)) for role in self.ROLES]


@dataclass(frozen=True)
class RobotParams:
    """Everything about the robot that planning, perception and IO need."""

    file: Path
    joint_names: tuple[str, ...]
    arm_urdf: Path
    base_frame: str
    tool_frame: str
    home_q: np.ndarray
    park_q: np.ndarray
    dh: DHParameters
    limits: JointLimits
    car_urdf: Path
    p_CarB: np.ndarray
    servo: ServoSpec
    motors: MotorSpec | None  # the tracks' ([motors]); None on another base
    base_control: BaseControlSpec
    pca9685: PCA9685Spec | None  # the PWM board's ([pca9685]); None for bus servos
    calibrations: tuple[ServoCalibration | BusServoCalibration, ...]
    camera: CameraSpec
    tool: ToolSpec
    calibration_file: Path | None = None
    uncalibrated: RobotParams | None = None
    # where a servo's calibration leaves part of a joint's URDF range out of its reach:
    # those joints, and the URDF's own limits (`limits` is then the part the servo reaches)
    servo_narrowed: tuple[str, ...] = ()
    urdf_limits: JointLimits | None = None
    dh_source: str = ""  # where the DH table in force came from
    # the robot's name (robot.toml's [robot] name; default: PACKAGED_ROBOT for the packaged
    # robot.toml, else its folder's name): whose calibrations are whose (models.calibration)
    name: str = ""
    parts: Parts = Parts()
    # joints of the URDF that the task holds still at an angle (rad; robot.toml's [arm.held]:
    # a wrist roll about a round peg's axis, a gripper's jaw closed on it), fixed in every
    # model built from it
    held_joints: dict[str, float] = dataclasses.field(default_factory=dict)
    bus: BusSpec | None = None  # the servo bus's ([bus]); None for PWM servos
    omni: OmniBaseSpec | None = None  # an omniwheel base's ([omni]); None on tracks
    task: TaskSpec = TaskSpec()  # where its board may stand ([task]; default: the packaged robot's)

    @property
    def as_built(self) -> RobotParams:
        """The robot as drawn in robot.toml, without the calibration overlay: what the
        simulator builds its world from (the scenario's errors come on top of it)."""
        return self.uncalibrated if self.uncalibrated is not None else self

    def velocity_limits(self) -> np.ndarray:
        """Per-joint speed a plan may use (rad/s): servo speed at the supply voltage, capped by
        the URDF's velocity limit."""
        return np.minimum(self.servo.speed_limit(), self.limits.velocity)

    def torque_limits(self) -> np.ndarray:
        """Per-joint torque a plan may use (N m), capped by the URDF's effort limit."""
        return np.minimum(self.servo.torque_limit(), self.limits.effort)

    def acceleration_limits(self) -> np.ndarray:
        """Per-joint acceleration a plan may use (rad/s^2)."""
        return np.full(N_JOINTS, self.servo.acceleration_limit_rad_s2)


def read_joint_limits(urdf: Path, joint_names: tuple[str, ...]) -> JointLimits:
    """Read position, velocity and effort limits of `joint_names` from a URDF."""
    try:
        root = ET.parse(urdf).getroot()
    except (OSError, ET.ParseError) as e:
        raise ModelFileError(urdf, f"cannot parse URDF: {e}") from None
    joints = {j.get("name"): j for j in root.findall("joint")}
    rows = []
    for name in joint_names:
        joint = joints.get(name)
        if joint is None:
            raise ModelFileError(urdf, f"no joint named '{name}' (joints: {sorted(joints)})")
        limit = joint.find("limit")
        if limit is None:
            raise ModelFileError(urdf, f"joint '{name}' has no <limit>")
        try:
            rows.append([float(limit.get(k)) for k in ("lower", "upper", "velocity", "effort")])
        except (TypeError, ValueError):
            raise ModelFileError(
                urdf, f"joint '{name}': <limit> needs lower, upper, velocity, effort"
            ) from None
    lower, upper, vel, eff = np.array(rows).T
    if np.any(lower >= upper):
        raise ModelFileError(urdf, f"a joint has lower >= upper: {lower} vs {upper}")
    return JointLimits(tuple(joint_names), lower, upper, vel, eff)


def load_robot_params(path: Path | str | None = None, calibration: Path | str | None = None) -> RobotParams:
    """Read a robot parameter file (default: the packaged `robot.toml`) and its URDF, with
    the overlay `calibration` (a calibration.toml, `pegbot.models.calibration`) on top when
    given.

    Raises `ParameterError` naming the key and the file for a missing, unknown or
    wrong key, and `ModelFileError` for an unreadable file.
    """
    path = Path(path) if path is not None else DEFAULT_PARAMS_FILE
    params = params_from_dict(read_toml(path), path)
    return params if calibration is None else with_calibration(params, calibration)


def with_calibration(params: RobotParams, calibration: Path | str) -> RobotParams:
    """`params`' robot as drawn with the calibration file at `calibration` laid over it
    (its `calibration_file`): `load_robot_params`' overlay, on a robot already loaded."""
    cal_path = Path(calibration)
    calibrated = calibrated_params(params, read_toml(cal_path), cal_path)
    return dataclasses.replace(calibrated, calibration_file=cal_path)


def calibrated_params(params: RobotParams, tables: dict, source: Path | str = "<calibration>") -> RobotParams:
    """`params`' robot as drawn with the overlay `tables` (calibration.toml's keys, as a
    dict) laid over it: what a calibration file would give, without writing one."""
    from pegbot.models.calibration import overlay

    base = params.as_built
    merged = overlay(read_toml(base.file), tables, Path(source), base)
    try:
        out = params_from_dict(merged, base.file)
    except ParameterError as e:
        raise ParameterError(source, e.key, e.reason) from None
    return dataclasses.replace(out, uncalibrated=base)


def params_from_dict(data: dict, path: Path) -> RobotParams:
    """Validate robot parameters given as a dict (the parsed robot.toml at `path`)."""
    root = Table(data, path)
    arm = _read_arm(root, path)
    car_urdf, p_CarB = _read_car(root, path)
    servo = _read_table(root, "servo", ServoSpec)
    base_control = _read_table(root, "base_control", BaseControlSpec)
    pca, bus = _one_of(root, path, "the arm's servos are driven", ("pca9685", PCA9685Spec), ("bus", BusSpec))
    motors, omni = _one_of(root, path, "the base is driven", ("motors", MotorSpec), ("omni", OmniBaseSpec))
    top, top_key = (motors.max_speed_m_s, "motors") if motors is not None else (omni.max_speed_m_s, "omni")
    if omni is None and base_control.hole_distance_m > 0:
        raise ParameterError(
            path, "base_control.hole_distance_m", "a base on tracks cannot move sideways: leave it out"
        )
    for name in ("max_speed_m_s", "search_speed_m_s"):
        if getattr(base_control, name) > top:
            raise ParameterError(
                path, f"base_control.{name}", f"must not exceed {top_key}.max_speed_m_s ({top})"
            )
    calibrations = _read_servos(root, path, arm["joint_names"], bus)
    arm = _within_servo_reach(arm, calibrations, path)
    camera = _read_camera(root)
    tool = _read_table(root, "tool", ToolSpec)
    name = _read_name(root, path)
    parts = _read_parts(root)
    task = _read_table(root, "task", TaskSpec) if root.has("task") else TaskSpec()
    root.finish()
    return RobotParams(
        file=path,
        name=name,
        parts=parts,
        **arm,
        car_urdf=car_urdf,
        p_CarB=p_CarB,
        servo=servo,
        motors=motors,
        base_control=base_control,
        pca9685=pca,
        calibrations=calibrations,
        camera=camera,
        tool=tool,
        bus=bus,
        omni=omni,
        task=task,
    )


def _one_of(root: Table, path: Path, what: str, *tables: tuple[str, type]) -> list:
    """Exactly one of `tables` ((name, dataclass), ...) read, the others None: how `what`."""
    present = [name for name, _ in tables if root.has(name)]
    if len(present) != 1:
        names = " or ".join(f"[{name}]" for name, _ in tables)
        why = f"has both {' and '.join(f'[{n}]' for n in present)}" if present else "has neither"
        key = present[-1] if present else tables[0][0]
        raise ParameterError(path, key, f"{why}: {what} through {names}, one of them")
    return [_read_table(root, name, cls) if name in present else None for name, cls in tables]


_NAME_CHARS = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-.")


def _read_parts(root: Table) -> Parts:
    """`[parts]`: a kind name per role (default: the packaged robot's)."""
    if not root.has("parts"):
        return Parts()
    t = root.table("parts")
    parts = Parts(**{role: t.str(role, getattr(Parts, role)) for role in Parts.ROLES})
    t.finish()
    return parts


def _read_name(root: Table, path: Path) -> str:
    """`[robot] name` (letters, digits, '_', '-', '.'): a robot's folder's name unless
    robot.toml names it (a packaged robot's folder is its name)."""
    default = Path(path).resolve().parent.name
    if not root.has("robot"):
        return check_robot_name(default, path, "robot.name")
    t = root.table("robot")
    name = t.str("name", default)
    t.finish()
    return check_robot_name(name, path, "robot.name")


def robot_name_from(folder: str) -> str:
    """A robot name made of a folder's name: each character a name cannot hold made '-'."""
    name = "".join(c if c in _NAME_CHARS else "-" for c in folder).lstrip(".")
    return name or "robot"


def check_robot_name(name: str, path, key: str) -> str:
    """`name` if it can name a folder of calibrations (letters, digits, '_', '-', '.'), else
    a ParameterError at `key` of `path`."""
    if not name or name.startswith(".") or not set(name) <= _NAME_CHARS:
        raise ParameterError(
            path, key, f"{name!r} cannot name a robot: use letters, digits, '_', '-' or '.' (not first)"
        )
    return name


# a servo's reach inside the URDF's limit by less than this (rad) leaves the limit as it is
REACH_TOL_RAD = 1e-9


def _within_servo_reach(arm: dict, calibrations, path: Path) -> dict:
    """The arm's fields with each joint's limits narrowed to what its servo's pulse range
    reaches under its calibration (a horn a few degrees round on its spline leaves one end
    of a 180-degree joint out of a 180-degree servo's reach), and the home and park poses
    brought inside. A servo that reaches none of its joint's range is a ParameterError."""
    limits = arm["limits"]
    lower, upper = limits.lower.copy(), limits.upper.copy()
    narrowed = []
    for j, cal in enumerate(calibrations):
        lo, hi = cal.reach_rad()
        if lo > lower[j] + REACH_TOL_RAD or hi < upper[j] - REACH_TOL_RAD:
            narrowed.append(cal.joint)
        lower[j], upper[j] = max(lower[j], lo), min(upper[j], hi)
        if lower[j] >= upper[j]:
            raise ParameterError(
                path,
                f"servos.{cal.joint}",
                f"its servo reaches {lo:.4f} to {hi:.4f} rad, none of the joint's "
                f"{limits.lower[j]:.4f} to {limits.upper[j]:.4f} rad: check joint_zero_horn_rad "
                "and direction",
            )
    if not narrowed:
        return arm
    in_force = dataclasses.replace(limits, lower=lower, upper=upper)
    return arm | {
        "limits": in_force,
        "urdf_limits": limits,
        "servo_narrowed": tuple(narrowed),
        "home_q": np.clip(arm["home_q"], lower, upper),
        "park_q": np.clip(arm["park_q"], lower, upper),
    }


# robot.toml's [arm.dh], where given, must agree with the URDF's joints this closely
DH_AGREEMENT_TOL = 1e-6  # m for a and d, rad for alpha


def _dh_in_force(
    urdf: Path, base: str, joints, tool: str, given: DHParameters | None, path: Path, held: dict[str, float]
):
    """The DH table read from the URDF (`pegbot.models.urdf_arm`), checked against
    robot.toml's `[arm.dh]` where that is given; and where the table came from."""
    from pegbot.models.urdf_arm import dh_from_urdf

    table = dh_from_urdf(urdf, base, joints, tool, held)
    try:
        dh = DHParameters(**table)
    except FieldError as e:
        raise ParameterError(urdf, "arm.urdf", f"the URDF's arm gives DH {e.field}: {e.reason}") from None
    if given is None:
        return dh, f"{urdf.name} (the joints' origins and axes)"
    for name in ("alpha", "a", "d"):
        for i, (mine, theirs) in enumerate(zip(getattr(given, name), getattr(dh, name), strict=True)):
            if abs(mine - theirs) > DH_AGREEMENT_TOL:
                unit = "rad" if name == "alpha" else "m"
                raise ParameterError(
                    path,
                    f"arm.dh.{name}",
                    f"row {i + 1} is {mine:g} {unit} but the URDF {urdf.name} gives {theirs:g} {unit} "
                    f"(joint {joints[i]}): the URDF is the model; fix the table or leave it out",
                )
    return dh, f"{urdf.name} (the joints' origins and axes; robot.toml's [arm.dh] agrees)"


def _check_held(urdf: Path, held: dict[str, float], joint_names, path: Path) -> None:
    """Each held joint a revolute joint of the URDF, not one the plan moves, held within its
    URDF limits (rad)."""
    for name, angle in held.items():
        if name in joint_names:
            raise ParameterError(
                path, f"arm.held.{name}", "is one of arm.joint_names: a joint is moved or held"
            )
        try:
            limits = read_joint_limits(urdf, (name,))
        except ModelFileError as e:
            raise ParameterError(path, f"arm.held.{name}", e.reason) from None
        if not limits.contains(np.array([angle])):
            raise ParameterError(
                path,
                f"arm.held.{name}",
                f"{angle} rad lies outside its URDF limits [{limits.lower[0]}, {limits.upper[0]}] rad",
            )


def _read_arm(root: Table, path: Path) -> dict:
    """`[arm]` and `[arm.dh]`: the joints, the URDF and its joint limits, the frames, the
    home and park poses (rad, within the limits); RobotParams' arm fields by name."""
    arm = root.table("arm")
    joint_names = arm.strs("joint_names", N_JOINTS)
    arm_urdf = (path.parent / arm.str("urdf")).resolve()
    base_frame = arm.str("base_frame")
    tool_frame = arm.str("tool_frame")
    home_q = np.array(arm.floats("home_q", 4))
    park_q = np.array(arm.floats("park_q", 4, tuple(home_q)))
    given = None
    if arm.has("dh"):
        dh_t = arm.table("dh")
        given = read_dataclass(DHParameters, dh_t)
        dh_t.finish()
    held = {}
    if arm.has("held"):
        held_t = arm.table("held")
        held = {name: held_t.float(name) for name in list(held_t.data)}
        held_t.finish()
    arm.finish()
    if not arm_urdf.is_file():
        raise ParameterError(path, "arm.urdf", f"file {arm_urdf} does not exist")
    check_urdf_files(arm_urdf)
    _check_held(arm_urdf, held, joint_names, path)
    dh, dh_source = _dh_in_force(arm_urdf, base_frame, joint_names, tool_frame, given, path, held)
    limits = read_joint_limits(arm_urdf, joint_names)
    for name, q in (("home_q", home_q), ("park_q", park_q)):
        if not limits.contains(q):
            raise ParameterError(
                path, f"arm.{name}", f"{q.tolist()} rad lies outside the URDF's joint limits"
            )
    return {
        "joint_names": joint_names,
        "arm_urdf": arm_urdf,
        "base_frame": base_frame,
        "tool_frame": tool_frame,
        "home_q": home_q,
        "park_q": park_q,
        "dh": dh,
        "dh_source": dh_source,
        "held_joints": held,
        "limits": limits,
    }


def _read_car(root: Table, path: Path) -> tuple[Path, np.ndarray]:
    """`[car]`: its URDF and the arm's base on it, p_CarB (m)."""
    car = root.table("car")
    car_urdf = (path.parent / car.str("urdf")).resolve()
    p_CarB = np.array(car.floats("p_CarB", 3))
    if np.any(np.abs(p_CarB) > MAX_PART_M):
        raise car.error(
            "p_CarB", f"{p_CarB.tolist()} m is over {MAX_PART_M:g} m on a small car: lengths are in metres"
        )
    car.finish()
    if not car_urdf.is_file():
        raise ParameterError(path, "car.urdf", f"file {car_urdf} does not exist")
    check_urdf_files(car_urdf)
    return car_urdf, p_CarB


def _read_servos(
    root: Table, path: Path, joint_names: tuple[str, ...], bus: BusSpec | None
) -> tuple[ServoCalibration | BusServoCalibration, ...]:
    """`[servos.NAME]`: one calibration per joint, in joint order, on distinct channels (a
    PWM servo's two-point line) or IDs (a bus servo's zero step, with `bus`)."""
    servos = root.tables("servos")
    missing = [j for j in joint_names if j not in servos]
    if missing:
        raise ParameterError(path, f"servos.{missing[0]}", "missing; every joint needs a servo table")
    extra = [k for k in servos if k not in joint_names]
    if extra:
        raise ParameterError(path, f"servos.{extra[0]}", f"unknown joint; joints are {list(joint_names)}")
    calibrations = []
    for j in joint_names:
        if bus is None:
            calibrations.append(read_dataclass(ServoCalibration, servos[j], joint=j))
        else:
            calibrations.append(
                read_dataclass(BusServoCalibration, servos[j], joint=j, steps_per_turn=bus.steps_per_turn)
            )
        servos[j].finish()
    calibrations = tuple(calibrations)
    channels = [c.channel for c in calibrations]
    if len(set(channels)) != len(channels):
        key = "channel" if bus is None else "id"
        raise ParameterError(path, f"servos.*.{key}", f"{key}s must differ, got {channels}")
    return calibrations


def _read_camera(root: Table) -> CameraSpec:
    """`[camera]`, `[camera.depth]` (with its Min-Z per profile, m) and `[camera.color]`."""
    c = root.table("camera")
    if not c.has("depth"):  # a colour-only camera: no depth figures
        camera = read_dataclass(
            CameraSpec,
            c,
            intrinsics=read_dataclass(CameraIntrinsics, c),
            depth=None,
            color=_read_table(c, "color", ColorStreamSpec),
            depth_max_m=0.0,
            depth_unit_m=0.0,
        )
        c.finish()
        return camera
    d = c.table("depth")
    mz = d.table("min_z_m")
    min_z = {k: mz.float(k, positive=True) for k in list(mz.data)}
    mz.finish()
    depth = read_dataclass(DepthStreamSpec, d, min_z_m=min_z)
    d.finish()
    camera = read_dataclass(
        CameraSpec,
        c,
        intrinsics=read_dataclass(CameraIntrinsics, c),
        depth=depth,
        color=_read_table(c, "color", ColorStreamSpec),
    )
    c.finish()
    return camera


def _read_table(root: Table, name: str, cls):
    """Dataclass `cls` read from table `name`, every key of which it must use."""
    t = root.table(name)
    value = read_dataclass(cls, t)
    t.finish()
    return value
