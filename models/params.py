"""The robot's parameters: typed, validated dataclasses read from `robot.toml` and the URDF."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pegbot.models.exceptions import ModelFileError, ParameterError
from pegbot.models.toml_table import Table, read_toml

DATA_DIR = Path(__file__).resolve().parent / "data"
DEFAULT_PARAMS_FILE = DATA_DIR / "robot.toml"
N_JOINTS = 4


@dataclass(frozen=True)
class DHParameters:
    """Standard (distal) DH table: row i = (alpha_i rad, a_i m, d_i m); theta_i is joint i."""

    alpha: tuple[float, ...]
    a: tuple[float, ...]
    d: tuple[float, ...]

    @property
    def l1(self) -> float:
        """Height of the shoulder axis above B (m)."""
        return self.d[0]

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
    """Hobby-servo figures: torque and speed against supply voltage, and usable shares."""

    model: str
    voltages_v: tuple[float, ...]
    stall_torque_nm: tuple[float, ...]
    no_load_speed_rad_s: tuple[float, ...]
    supply_voltage_v: float
    usable_torque_fraction: float
    usable_speed_fraction: float
    acceleration_limit_rad_s2: float
    dead_band_us: float
    mass_kg: float
    stiffness_nm_per_rad: float
    damping_nms_per_rad: float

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
    """The track motors seen from the car: top speed (m/s), dead zone (m/s), lag (s), PWM."""

    max_speed_m_s: float
    dead_zone_m_s: float
    time_constant_s: float
    pwm_max: int
    pwm_dead_zone: int

    def speed_to_pwm(self, v_m_s: float) -> tuple[int, int]:
        """Signed speed (m/s) -> (PWM duty 0..pwm_max, direction +1 ahead / -1 back), clamped;
        speeds inside the dead zone give 0, others map linearly onto [pwm_dead_zone, pwm_max]."""
        v = max(-self.max_speed_m_s, min(self.max_speed_m_s, float(v_m_s)))
        if abs(v) < self.dead_zone_m_s:
            return 0, 1
        span = (abs(v) - self.dead_zone_m_s) / (self.max_speed_m_s - self.dead_zone_m_s)
        duty = int(round(self.pwm_dead_zone + span * (self.pwm_max - self.pwm_dead_zone)))
        return min(duty, self.pwm_max), (1 if v > 0 else -1)


@dataclass(frozen=True)
class BaseControlSpec:
    """Base alignment: gain (1/s), dead band (m), speeds (m/s), lost-target timeout (s)."""

    gain_per_s: float
    dead_band_m: float
    max_speed_m_s: float
    min_speed_m_s: float
    search_speed_m_s: float
    lost_timeout_s: float


@dataclass(frozen=True)
class PCA9685Spec:
    """PCA9685 PWM board: internal oscillator (Hz), steps per period, frame rate (Hz)."""

    oscillator_hz: float
    steps: int
    frame_hz: float
    i2c_address: int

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
class ServoCalibration:
    """One joint's servo: channel, pulse widths at two horn angles, and its mounting.

    horn angle (rad) = joint_zero_horn_rad + direction * joint angle (rad);
    pulse width is linear in the horn angle through the two measured points.
    """

    joint: str
    channel: int
    pulse_us: tuple[float, float]
    horn_angle_rad: tuple[float, float]
    direction: int
    joint_zero_horn_rad: float
    pulse_min_us: float
    pulse_max_us: float

    @property
    def us_per_rad(self) -> float:
        """Pulse width change per radian of joint motion (us/rad), signed."""
        (p0, p1), (h0, h1) = self.pulse_us, self.horn_angle_rad
        return self.direction * (p1 - p0) / (h1 - h0)

    def joint_to_pulse_us(self, q_rad: np.ndarray | float) -> np.ndarray:
        """Joint angle (rad) to pulse width (us), clamped to [pulse_min_us, pulse_max_us]."""
        (p0, p1), (h0, h1) = self.pulse_us, self.horn_angle_rad
        horn = self.joint_zero_horn_rad + self.direction * np.asarray(q_rad, dtype=float)
        pulse = p0 + (horn - h0) * (p1 - p0) / (h1 - h0)
        return np.clip(pulse, self.pulse_min_us, self.pulse_max_us)

    def pulse_us_to_joint(self, pulse_us: np.ndarray | float) -> np.ndarray:
        """Pulse width (us) to joint angle (rad)."""
        (p0, p1), (h0, h1) = self.pulse_us, self.horn_angle_rad
        horn = h0 + (np.asarray(pulse_us, dtype=float) - p0) * (h1 - h0) / (p1 - p0)
        return (horn - self.joint_zero_horn_rad) / self.direction


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics (px) of the colour stream."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class CameraSpec:
    """The RGB-D camera: intrinsics, frame rate (Hz), depth range (m), depth unit (m/count),
    mount X_EC."""

    intrinsics: CameraIntrinsics
    frame_rate_hz: float
    depth_min_m: float
    depth_max_m: float
    depth_unit_m: float
    mass_kg: float
    R_EC: np.ndarray
    p_EC: np.ndarray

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

    p_ET: tuple[float, float]
    peg_radius_m: float
    peg_length_m: float


@dataclass(frozen=True)
class RobotParams:
    """Everything about the robot that planning, perception and IO need."""

    file: Path
    joint_names: tuple[str, ...]
    arm_urdf: Path
    base_frame: str
    tool_frame: str
    home_q: np.ndarray
    dh: DHParameters
    limits: JointLimits
    car_urdf: Path
    p_CarB: np.ndarray
    servo: ServoSpec
    motors: MotorSpec
    base_control: BaseControlSpec
    pca9685: PCA9685Spec
    calibrations: tuple[ServoCalibration, ...]
    camera: CameraSpec
    tool: ToolSpec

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
    joints = {j.get("name"): j for j in root.iter("joint")}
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


def _rotation(t: Table, name: str) -> np.ndarray:
    rows = t._get(name, Table._MISSING)
    if not isinstance(rows, list) or len(rows) != 3:
        raise t.error(name, f"must be a 3x3 list of rows, got {rows!r}")
    R = np.array([Table({"r": r}, t.file).floats("r", 3) for r in rows])
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
        raise t.error(name, f"must be a rotation matrix (orthonormal, det +1), got {R.tolist()}")
    return R


def _calibration(t: Table, joint: str) -> ServoCalibration:
    pulse = t.floats("pulse_us", 2)
    horn = t.floats("horn_angle_rad", 2)
    if pulse[0] == pulse[1] or horn[0] == horn[1]:
        raise t.error("pulse_us", "the two calibration points must differ in pulse and angle")
    cal = ServoCalibration(
        joint=joint,
        channel=t.int("channel", choices=tuple(range(16))),
        pulse_us=pulse,
        horn_angle_rad=horn,
        direction=t.int("direction", choices=(-1, 1)),
        joint_zero_horn_rad=t.float("joint_zero_horn_rad"),
        pulse_min_us=t.float("pulse_min_us", positive=True),
        pulse_max_us=t.float("pulse_max_us", positive=True),
    )
    if cal.pulse_min_us >= cal.pulse_max_us:
        raise t.error("pulse_min_us", f"must be below pulse_max_us ({cal.pulse_max_us})")
    t.finish()
    return cal


def _check_dh_structure(path: Path, dh: DHParameters) -> None:
    """The analytic kinematics need a yaw joint then three parallel pitch joints."""
    if not math.isclose(dh.alpha[0], math.pi / 2, abs_tol=1e-12):
        raise ParameterError(
            path, "arm.dh.alpha", f"alpha_1 must be pi/2 (yaw then pitch), got {dh.alpha[0]}"
        )
    if any(abs(x) > 1e-12 for x in dh.alpha[1:]) or any(abs(x) > 1e-12 for x in dh.d[1:]):
        raise ParameterError(path, "arm.dh", "joints 2-4 must be parallel: alpha_2..4 = 0 and d_2..4 = 0")
    if abs(dh.a[0]) > 1e-12 or any(x <= 0.0 for x in dh.a[1:]):
        raise ParameterError(path, "arm.dh.a", f"need a_1 = 0 and a_2..4 > 0 (m), got {list(dh.a)}")


def load_robot_params(path: Path | str | None = None) -> RobotParams:
    """Read a robot parameter file (default: the packaged `robot.toml`) and its URDF.

    Raises `ParameterError` naming the key and the file for a missing, unknown or
    wrong key, and `ModelFileError` for an unreadable file.
    """
    path = Path(path) if path is not None else DEFAULT_PARAMS_FILE
    root = Table(read_toml(path), path)

    arm = root.table("arm")
    joint_names = arm.strs("joint_names", N_JOINTS)
    arm_urdf = (path.parent / arm.str("urdf")).resolve()
    base_frame = arm.str("base_frame")
    tool_frame = arm.str("tool_frame")
    home_q = np.array(arm.floats("home_q", 4))
    dh_t = arm.table("dh")
    dh = DHParameters(dh_t.floats("alpha", 4), dh_t.floats("a", 4), dh_t.floats("d", 4))
    dh_t.finish()
    arm.finish()
    if not arm_urdf.is_file():
        raise ParameterError(path, "arm.urdf", f"file {arm_urdf} does not exist")
    limits = read_joint_limits(arm_urdf, joint_names)
    if not limits.contains(home_q):
        raise ParameterError(
            path, "arm.home_q", f"{home_q.tolist()} rad lies outside the URDF's joint limits"
        )

    car = root.table("car")
    car_urdf = (path.parent / car.str("urdf")).resolve()
    p_CarB = np.array(car.floats("p_CarB", 3))
    car.finish()
    if not car_urdf.is_file():
        raise ParameterError(path, "car.urdf", f"file {car_urdf} does not exist")

    s = root.table("servo")
    servo = ServoSpec(
        model=s.str("model"),
        voltages_v=s.floats("voltages_v"),
        stall_torque_nm=s.floats("stall_torque_nm"),
        no_load_speed_rad_s=s.floats("no_load_speed_rad_s"),
        supply_voltage_v=s.float("supply_voltage_v", positive=True),
        usable_torque_fraction=s.float("usable_torque_fraction", positive=True),
        usable_speed_fraction=s.float("usable_speed_fraction", positive=True),
        acceleration_limit_rad_s2=s.float("acceleration_limit_rad_s2", positive=True),
        dead_band_us=s.float("dead_band_us"),
        mass_kg=s.float("mass_kg", positive=True),
        stiffness_nm_per_rad=s.float("stiffness_nm_per_rad", positive=True),
        damping_nms_per_rad=s.float("damping_nms_per_rad", positive=True),
    )
    n = len(servo.voltages_v)
    if n < 1 or len(servo.stall_torque_nm) != n or len(servo.no_load_speed_rad_s) != n:
        raise s.error("voltages_v", "voltages_v, stall_torque_nm and no_load_speed_rad_s need equal lengths")
    if list(servo.voltages_v) != sorted(servo.voltages_v):
        raise s.error("voltages_v", f"must be increasing, got {list(servo.voltages_v)}")
    for name in ("usable_torque_fraction", "usable_speed_fraction"):
        if getattr(servo, name) > 1.0:
            raise s.error(name, f"must be in (0, 1], got {getattr(servo, name)}")
    try:
        servo.stall_torque()
    except ValueError as e:
        raise s.error("supply_voltage_v", str(e)) from None
    s.finish()

    m = root.table("motors")
    motors = MotorSpec(
        max_speed_m_s=m.float("max_speed_m_s", positive=True),
        dead_zone_m_s=m.float("dead_zone_m_s"),
        time_constant_s=m.float("time_constant_s", positive=True),
        pwm_max=m.int("pwm_max"),
        pwm_dead_zone=m.int("pwm_dead_zone"),
    )
    if not 0 <= motors.dead_zone_m_s < motors.max_speed_m_s:
        raise m.error("dead_zone_m_s", f"must be in [0, max_speed_m_s), got {motors.dead_zone_m_s}")
    if not 0 <= motors.pwm_dead_zone < motors.pwm_max <= 255:
        raise m.error("pwm_dead_zone", "need 0 <= pwm_dead_zone < pwm_max <= 255")
    m.finish()

    b = root.table("base_control")
    base_control = BaseControlSpec(
        gain_per_s=b.float("gain_per_s", positive=True),
        dead_band_m=b.float("dead_band_m", positive=True),
        max_speed_m_s=b.float("max_speed_m_s", positive=True),
        min_speed_m_s=b.float("min_speed_m_s"),
        search_speed_m_s=b.float("search_speed_m_s", positive=True),
        lost_timeout_s=b.float("lost_timeout_s", positive=True),
    )
    for name in ("max_speed_m_s", "search_speed_m_s"):
        if getattr(base_control, name) > motors.max_speed_m_s:
            raise b.error(name, f"must not exceed motors.max_speed_m_s ({motors.max_speed_m_s})")
    if not 0 <= base_control.min_speed_m_s <= base_control.max_speed_m_s:
        raise b.error("min_speed_m_s", "must be in [0, max_speed_m_s]")
    b.finish()

    p = root.table("pca9685")
    pca = PCA9685Spec(
        oscillator_hz=p.float("oscillator_hz", positive=True),
        steps=p.int("steps"),
        frame_hz=p.float("frame_hz", positive=True),
        i2c_address=p.int("i2c_address", choices=tuple(range(0x08, 0x78))),
    )
    p.finish()

    servos = root.tables("servos")
    missing = [j for j in joint_names if j not in servos]
    if missing:
        raise ParameterError(path, f"servos.{missing[0]}", "missing; every joint needs a servo table")
    extra = [k for k in servos if k not in joint_names]
    if extra:
        raise ParameterError(path, f"servos.{extra[0]}", f"unknown joint; joints are {list(joint_names)}")
    calibrations = tuple(_calibration(servos[j], j) for j in joint_names)
    channels = [c.channel for c in calibrations]
    if len(set(channels)) != len(channels):
        raise ParameterError(path, "servos.*.channel", f"channels must differ, got {channels}")

    c = root.table("camera")
    intr = CameraIntrinsics(
        width=c.int("width"),
        height=c.int("height"),
        fx=c.float("fx", positive=True),
        fy=c.float("fy", positive=True),
        cx=c.float("cx"),
        cy=c.float("cy"),
    )
    camera = CameraSpec(
        intrinsics=intr,
        frame_rate_hz=c.float("frame_rate_hz", positive=True),
        depth_min_m=c.float("depth_min_m", positive=True),
        depth_max_m=c.float("depth_max_m", positive=True),
        depth_unit_m=c.float("depth_unit_m", positive=True),
        mass_kg=c.float("mass_kg", positive=True),
        R_EC=_rotation(c, "R_EC"),
        p_EC=np.array(c.floats("p_EC", 3)),
    )
    c.finish()

    t = root.table("tool")
    tool = ToolSpec(
        p_ET=t.floats("p_ET", 2),
        peg_radius_m=t.float("peg_radius_m", positive=True),
        peg_length_m=t.float("peg_length_m", positive=True),
    )
    t.finish()
    root.finish()

    _check_dh_structure(path, dh)
    return RobotParams(
        file=path,
        joint_names=joint_names,
        arm_urdf=arm_urdf,
        base_frame=base_frame,
        tool_frame=tool_frame,
        home_q=home_q,
        dh=dh,
        limits=limits,
        car_urdf=car_urdf,
        p_CarB=p_CarB,
        servo=servo,
        motors=motors,
        base_control=base_control,
        pca9685=pca,
        calibrations=calibrations,
        camera=camera,
        tool=tool,
    )
