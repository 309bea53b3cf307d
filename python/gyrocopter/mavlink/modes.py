"""Autopilot flight modes as MAVLink carries them (docs/field.md, "MAVLink facts").

HEARTBEAT ``custom_mode`` is the ArduCopter mode number (GUIDED = 4,
LOITER = 5); for PX4 it packs the main mode in byte 2 and the sub mode in
byte 3 (OFFBOARD = main mode 6, so 0x00060000). MAV_CMD_DO_SET_MODE takes
param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED (1), param2 = the ArduCopter
mode or PX4 main mode, param3 = the PX4 sub mode. The mode in which the
companion computer commands the vehicle is the *control mode*: GUIDED or
OFFBOARD; the *hand-over mode* is the one the pilot flies in before
handing over (LOITER / POSCTL by default).
"""
from __future__ import annotations

AUTOPILOTS = ("ardupilot", "px4")

ARDUCOPTER_MODES = {"STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4,
                    "LOITER": 5, "RTL": 6, "CIRCLE": 7, "LAND": 9, "DRIFT": 11, "SPORT": 13,
                    "FLIP": 14, "AUTOTUNE": 15, "POSHOLD": 16, "BRAKE": 17, "THROW": 18,
                    "SMART_RTL": 21}
ARDUCOPTER_GUIDED = ARDUCOPTER_MODES["GUIDED"]
ARDUCOPTER_LOITER = ARDUCOPTER_MODES["LOITER"]

PX4_MAIN_MODES = {"MANUAL": 1, "ALTCTL": 2, "POSCTL": 3, "AUTO": 4, "ACRO": 5, "OFFBOARD": 6,
                  "STABILIZED": 7}
PX4_AUTO_SUB_MODES = {"READY": 1, "TAKEOFF": 2, "LOITER": 3, "MISSION": 4, "RTL": 5, "LAND": 6}
PX4_MAIN_POSCTL = PX4_MAIN_MODES["POSCTL"]
PX4_MAIN_AUTO = PX4_MAIN_MODES["AUTO"]
PX4_MAIN_OFFBOARD = PX4_MAIN_MODES["OFFBOARD"]
PX4_SUB_AUTO_LOITER = PX4_AUTO_SUB_MODES["LOITER"]

MAV_AUTOPILOT = {"ardupilot": 3, "px4": 12}   # MAV_AUTOPILOT_ARDUPILOTMEGA, MAV_AUTOPILOT_PX4
HANDOVER_MODES = {"ardupilot": "LOITER", "px4": "POSCTL"}
CONTROL_MODES = {"ardupilot": "GUIDED", "px4": "OFFBOARD"}


def check_autopilot(autopilot):
    if autopilot not in AUTOPILOTS:
        raise ValueError(f"autopilot must be one of {AUTOPILOTS}, got {autopilot!r}")
    return autopilot


def px4_custom_mode(main_mode, sub_mode=0):
    """PX4 custom_mode word of HEARTBEAT: main mode in byte 2, sub mode in byte 3."""
    return (int(main_mode) << 16) | (int(sub_mode) << 24)


def custom_mode(autopilot, name):
    """HEARTBEAT custom_mode of the mode ``name`` (e.g. "LOITER", "POSCTL", "AUTO_LOITER")."""
    check_autopilot(autopilot)
    key = str(name).upper()
    if autopilot == "ardupilot":
        if key not in ARDUCOPTER_MODES:
            raise ValueError(f"unknown ArduCopter mode {name!r}; one of {sorted(ARDUCOPTER_MODES)}")
        return ARDUCOPTER_MODES[key]
    main, _, sub = key.partition("_")
    if main == "AUTO" and sub:
        if sub not in PX4_AUTO_SUB_MODES:
            raise ValueError(f"unknown PX4 mode {name!r}")
        return px4_custom_mode(PX4_MAIN_AUTO, PX4_AUTO_SUB_MODES[sub])
    if key not in PX4_MAIN_MODES:
        raise ValueError(f"unknown PX4 mode {name!r}; one of {sorted(PX4_MAIN_MODES)} or AUTO_<sub>")
    return px4_custom_mode(PX4_MAIN_MODES[key])


def set_mode_params(autopilot, name):
    """(param2, param3) of MAV_CMD_DO_SET_MODE for the mode ``name``."""
    word = custom_mode(autopilot, name)
    if autopilot == "ardupilot":
        return float(word), 0.0
    return float((word >> 16) & 0xFF), float((word >> 24) & 0xFF)


def same_mode(autopilot, a, b):
    """Do two custom_mode words name the same mode (PX4: main mode, and sub mode for AUTO)?"""
    if autopilot == "ardupilot":
        return int(a) == int(b)
    main_a, main_b = (int(a) >> 16) & 0xFF, (int(b) >> 16) & 0xFF
    if main_a != main_b:
        return False
    return main_a != PX4_MAIN_AUTO or ((int(a) >> 24) & 0xFF) == ((int(b) >> 24) & 0xFF)


def is_control_mode(autopilot, word):
    """True in GUIDED (ArduCopter) / OFFBOARD (PX4)."""
    return same_mode(autopilot, word, custom_mode(autopilot, CONTROL_MODES[autopilot]))


def mode_name(autopilot, word):
    """Readable name of a custom_mode word (e.g. "LOITER", "AUTO_LOITER", "mode 42")."""
    word = int(word)
    if autopilot == "ardupilot":
        for name, number in ARDUCOPTER_MODES.items():
            if number == word:
                return name
        return f"mode {word}"
    main, sub = (word >> 16) & 0xFF, (word >> 24) & 0xFF
    for name, number in PX4_MAIN_MODES.items():
        if number == main:
            if main == PX4_MAIN_AUTO:
                for sname, snumber in PX4_AUTO_SUB_MODES.items():
                    if snumber == sub:
                        return f"AUTO_{sname}"
            return name
    return f"mode 0x{word:08x}"
