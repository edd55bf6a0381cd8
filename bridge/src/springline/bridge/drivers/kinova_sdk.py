"""ctypes view of Kinova's C SDK for the Jaco2 (USBCommandLayerUbuntu.so and friends).

Struct layouts, enums, functions and units as in ROBOTICS.md 4.4 (Kinova's KinovaTypes.h and
Kinova.API.USBCommandLayerUbuntu.h): angles in degrees, angular velocities in degrees/s, every
function returns an int with NO_ERROR_KINOVA (1) for success; C++ references are pointers at
the ABI level.
"""

from __future__ import annotations

import ctypes
from ctypes import POINTER, Structure, c_char, c_float, c_int, c_ubyte, c_uint

NO_ERROR_KINOVA = 1
ERROR_API_NOT_INITIALIZED = 2101
MAX_KINOVA_DEVICE = 20
SERIAL_LENGTH = 20
ANGULAR_POSITION = 2
ANGULAR_VELOCITY = 8
HAND_NOMOVEMENT = 0

ROBOT_TYPES = {
    0: "JACOV1_ASSISTIVE",
    1: "MICO_6DOF_SERVICE",
    2: "MICO_4DOF_SERVICE",
    3: "JACOV2_6DOF_SERVICE",
    4: "JACOV2_4DOF_SERVICE",
    5: "MICO_6DOF_ASSISTIVE",
    6: "JACOV2_6DOF_ASSISTIVE",
    7: "SPHERICAL_6DOF_SERVICE",
    8: "SPHERICAL_7DOF_SERVICE",
    254: "GENERIC_ROBOT",
    255: "ROBOT_ERROR",
}
"""KinovaTypes.h's enum ROBOT_TYPE, the value of QuickStatus.RobotType."""
SPHERICAL_7DOF_SERVICE = 8
"""The j2s7s300: kinova-ros (kinova_arm.cpp) maps every 7-joint Jaco robotType to it."""


def robot_type_name(value: int) -> str:
    """A RobotType value as KinovaTypes.h names it (or "unknown")."""
    return ROBOT_TYPES.get(value, "unknown")


class AngularInfo(Structure):
    """Seven actuator values (degrees or degrees/s)."""

    _fields_ = [(f"Actuator{i}", c_float) for i in range(1, 8)]


class FingersPosition(Structure):
    """Three finger values."""

    _fields_ = [("Finger1", c_float), ("Finger2", c_float), ("Finger3", c_float)]


class AngularPosition(Structure):
    """Joint angles (or velocities) and fingers: 40 bytes."""

    _fields_ = [("Actuators", AngularInfo), ("Fingers", FingersPosition)]


class CartesianInfo(Structure):
    """Tool pose: X, Y, Z (m), ThetaX, ThetaY, ThetaZ (rad)."""

    _fields_ = [(n, c_float) for n in ("X", "Y", "Z", "ThetaX", "ThetaY", "ThetaZ")]


class UserPosition(Structure):
    """A trajectory point's target: 76 bytes."""

    _fields_ = [
        ("Type", c_int),
        ("Delay", c_float),
        ("CartesianPosition", CartesianInfo),
        ("Actuators", AngularInfo),
        ("HandMode", c_int),
        ("Fingers", FingersPosition),
    ]


class Limitation(Structure):
    """Speed, force and acceleration limitations: 36 bytes."""

    _fields_ = [
        (n, c_float)
        for n in (
            "speedParameter1",
            "speedParameter2",
            "speedParameter3",
            "forceParameter1",
            "forceParameter2",
            "forceParameter3",
            "accelerationParameter1",
            "accelerationParameter2",
            "accelerationParameter3",
        )
    ]


class TrajectoryPoint(Structure):
    """One point sent with SendAdvanceTrajectory: 120 bytes."""

    _fields_ = [
        ("Position", UserPosition),
        ("LimitationsActive", c_int),
        ("SynchroType", c_int),
        ("Limitations", Limitation),
    ]


class TrajectoryFIFO(Structure):
    """State of the arm's trajectory buffer."""

    _fields_ = [("TrajectoryCount", c_uint), ("UsedPercentage", c_float), ("MaxSize", c_uint)]


class KinovaDevice(Structure):
    """One device found by GetDevices: 60 bytes (Kinova.API.USBCommLayerUbuntu.h).

    SerialNumber identifies the arm when several are plugged in (`--kinova-serial`).
    """

    _fields_ = [
        ("SerialNumber", c_char * SERIAL_LENGTH),
        ("Model", c_char * SERIAL_LENGTH),
        ("VersionMajor", c_int),
        ("VersionMinor", c_int),
        ("VersionRelease", c_int),
        ("DeviceType", c_int),
        ("DeviceID", c_int),
    ]


class QuickStatus(Structure):
    """Status flags from GetQuickStatus: 14 unsigned chars, RobotType at offset 11.

    Layout as in kinova-ros's KinovaTypes.h (checked there with g++ on x86-64).
    """

    _fields_ = [
        (n, c_ubyte)
        for n in (
            "Finger1Status",
            "Finger2Status",
            "Finger3Status",
            "RetractType",
            "RetractComplexity",
            "ControlEnableStatus",
            "ControlActiveModule",
            "ControlFrameType",
            "CartesianFaultState",
            "ForceControlStatus",
            "CurrentLimitationStatus",
            "RobotType",
            "RobotEdition",
            "TorqueSensorsStatus",
        )
    ]


SIGNATURES: dict[str, list] = {
    "InitAPI": [],
    "CloseAPI": [],
    "RefresDevicesList": [],
    "GetDevices": [POINTER(KinovaDevice * MAX_KINOVA_DEVICE), POINTER(c_int)],
    "SetActiveDevice": [KinovaDevice],
    "StartControlAPI": [],
    "StopControlAPI": [],
    "SetAngularControl": [],
    "SendAdvanceTrajectory": [TrajectoryPoint],
    "EraseAllTrajectories": [],
    "GetGlobalTrajectoryInfo": [POINTER(TrajectoryFIFO)],
    "GetAngularPosition": [POINTER(AngularPosition)],
    "GetAngularVelocity": [POINTER(AngularPosition)],
    "GetQuickStatus": [POINTER(QuickStatus)],
}
"""The functions the driver uses, with their argument types (all return int)."""


def load(path: str) -> ctypes.CDLL:
    """Load the SDK library at `path` and declare the signatures the driver uses."""
    lib = ctypes.CDLL(path)
    for name, args in SIGNATURES.items():
        fn = getattr(lib, name)
        fn.argtypes = args
        fn.restype = c_int
    return lib


def angles(info: AngularInfo) -> list[float]:
    """The seven actuator values of an AngularInfo."""
    return [float(getattr(info, f"Actuator{i}")) for i in range(1, 8)]


def set_angles(info: AngularInfo, values: list[float]) -> None:
    """Write seven actuator values into an AngularInfo."""
    for i, v in enumerate(values, start=1):
        setattr(info, f"Actuator{i}", float(v))
