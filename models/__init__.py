"""The robot's model: URDFs, parameters and their loaders, and the Drake plant builder."""

from pegbot.models.exceptions import ModelError, ModelFileError, ParameterError
from pegbot.models.params import (
    DATA_DIR,
    DEFAULT_PARAMS_FILE,
    N_JOINTS,
    CameraIntrinsics,
    CameraSpec,
    DHParameters,
    JointLimits,
    MotorSpec,
    PCA9685Spec,
    RobotParams,
    ServoCalibration,
    ServoSpec,
    ToolSpec,
    load_robot_params,
)

__all__ = [
    "DATA_DIR",
    "DEFAULT_PARAMS_FILE",
    "N_JOINTS",
    "CameraIntrinsics",
    "CameraSpec",
    "DHParameters",
    "JointLimits",
    "ModelError",
    "ModelFileError",
    "MotorSpec",
    "PCA9685Spec",
    "ParameterError",
    "RobotParams",
    "ServoCalibration",
    "ServoSpec",
    "ToolSpec",
    "load_robot_params",
]
