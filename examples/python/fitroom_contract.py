"""fitroom's shared-memory types and service names, declared from docs/contracts.md alone.

ctypes structures with the byte layout of the document's tables (``#[repr(C)]``,
little-endian, no implicit padding) and the iceoryx2 type names the kiosk's services were
created with: iceoryx2 checks a payload's and a user header's type name, size and
alignment when a service is opened.
"""

import ctypes
import math
import struct

import iceoryx2 as iox2

JOINTS = [
    "head", "neck", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_hand", "right_hand", "torso", "left_hip", "right_hip", "left_knee",
    "right_knee", "left_foot", "right_foot",
]  # fmt: skip
MEASURES = [
    "height_mm", "shoulder_width_mm", "head_height_mm", "head_width_mm",
    "height_direct_mm", "hip_height_mm", "elbow_fingertip_mm", "wrist_fingertip_mm",
    "shoulder_width_direct_mm", "hip_width_mm", "torso_height_mm",
]  # fmt: skip
BONES = [
    ("left_upper_arm", "left_shoulder", "left_elbow"),
    ("right_upper_arm", "right_shoulder", "right_elbow"),
    ("left_forearm", "left_elbow", "left_hand"),
    ("right_forearm", "right_elbow", "right_hand"),
    ("left_thigh", "left_hip", "left_knee"),
    ("right_thigh", "right_hip", "right_knee"),
    ("left_shin", "left_knee", "left_foot"),
    ("right_shin", "right_knee", "right_foot"),
    ("spine", "torso", "neck"),
    ("neck", "neck", "head"),
]
FRAME_FLAG_END_OF_STREAM = 1
# `SimulationParameters.garment_cut` codes (0: no size chosen) and their JSON names.
GARMENT_CUTS = {1: "men", 2: "women"}
# `SimulationParameters.floor_source` codes (0: no floor plane) and their JSON names.
FLOOR_SOURCES = {1: "recording", 2: "recording_gravity", 3: "estimated", 4: "installed"}
# `FrameHeader.floor` holds the floor plane the source reports (NiTE2's per-frame floor).
FRAME_FLAG_FLOOR = 2
# `FrameHeader.floor.normal` holds the up direction of a gravity sensor; its point is NaN.
FRAME_FLAG_GRAVITY = 4
PARAMETERS_FORMAT = "fitroom-simulation-parameters"

Vec3 = ctypes.c_float * 3


class CameraIntrinsics(ctypes.Structure):
    _fields_ = [
        ("width", ctypes.c_uint32),
        ("height", ctypes.c_uint32),
        ("fx", ctypes.c_float),
        ("fy", ctypes.c_float),
        ("cx", ctypes.c_float),
        ("cy", ctypes.c_float),
    ]

    @staticmethod
    def type_name() -> str:
        return "fitroom::CameraIntrinsics::v1"


class JointSample(ctypes.Structure):
    _fields_ = [("position_mm", Vec3), ("confidence", ctypes.c_float)]

    @staticmethod
    def type_name() -> str:
        return "fitroom::JointSample::v1"


class FloorPlane(ctypes.Structure):
    _fields_ = [("point_mm", Vec3), ("normal", Vec3)]

    @staticmethod
    def type_name() -> str:
        return "fitroom::FloorPlane::v1"


class FrameHeader(ctypes.Structure):
    """The user header of ``<root>/frames`` (336 bytes, alignment 8)."""

    _fields_ = [
        ("frame_id", ctypes.c_uint64),
        ("timestamp_us", ctypes.c_uint64),
        ("capture_monotonic_ns", ctypes.c_uint64),
        ("publish_monotonic_ns", ctypes.c_uint64),
        ("intrinsics", CameraIntrinsics),
        ("depth_unit_mm", ctypes.c_float),
        ("subject", ctypes.c_uint32),
        ("joints", JointSample * 15),
        ("source_id", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("floor", FloorPlane),
    ]

    @staticmethod
    def type_name() -> str:
        return "fitroom::FrameHeader::v2"


class SphereParameters(ctypes.Structure):
    _fields_ = [
        ("center_mm", Vec3),
        ("radius_mm", ctypes.c_float),
        ("radius_stddev_mm", ctypes.c_float),
        ("frames_used", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "fitroom::SphereParameters::v1"


class CapsuleParameters(ctypes.Structure):
    _fields_ = [
        ("start_mm", Vec3),
        ("start_radius_mm", ctypes.c_float),
        ("end_mm", Vec3),
        ("end_radius_mm", ctypes.c_float),
    ]

    @staticmethod
    def type_name() -> str:
        return "fitroom::CapsuleParameters::v1"


class SimulationParameters(ctypes.Structure):
    """The payload of ``<root>/simulation-parameters`` (936 bytes, alignment 8)."""

    _fields_ = [
        ("session", ctypes.c_uint64),
        ("first_timestamp_us", ctypes.c_uint64),
        ("last_timestamp_us", ctypes.c_uint64),
        ("last_capture_monotonic_ns", ctypes.c_uint64),
        ("emitted_monotonic_ns", ctypes.c_uint64),
        ("version", ctypes.c_uint32),
        ("subject", ctypes.c_uint32),
        ("source_id", ctypes.c_uint32),
        ("frames_used", ctypes.c_uint32),
        ("frames_rejected", ctypes.c_uint32),
        ("window", ctypes.c_uint32),
        ("body_mm", ctypes.c_float * 11),
        ("body_stddev_mm", ctypes.c_float * 11),
        ("spheres", SphereParameters * 15),
        ("avatar_scale", Vec3),
        ("garment_scale", Vec3),
        ("garment_id", ctypes.c_uint8 * 32),
        ("capsules", CapsuleParameters * 10),
        ("garment_size", ctypes.c_uint8 * 8),
        ("garment_cut", ctypes.c_uint32),
        ("garment_size_margin", ctypes.c_float),
        ("floor_point_mm", Vec3),
        ("floor_normal", Vec3),
        ("floor_source", ctypes.c_uint32),
        ("_pad_floor", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "fitroom::SimulationParameters::v1"


assert ctypes.sizeof(FrameHeader) == 336 and ctypes.alignment(FrameHeader) == 8
assert ctypes.sizeof(SimulationParameters) == 936
assert ctypes.alignment(SimulationParameters) == 8


def frame_payload_len(width: int, height: int) -> int:
    """``u16`` elements of a frame: the depth image, then the labels two to an element."""
    n = width * height
    return n + (n + 1) // 2


def node(prefix: str) -> "iox2.Node":
    """An iceoryx2 node in the kiosk's domain (``ipc.iceoryx2-prefix``; "" = iceoryx2's)."""
    config = iox2.config.default()
    if prefix:
        config.global_cfg.prefix = iox2.FileName.new(prefix)
    return (
        iox2.NodeBuilder.new()
        .config(config)
        .signal_handling_mode(iox2.SignalHandlingMode.HandleTerminationRequests)
        .create(iox2.ServiceType.Ipc)
    )


def _f32(v: float) -> float:
    """The f32 `v` as contract 3 writes it: the shortest decimal that reads back as the
    same f32 (`1774.0687`, not the double `1774.0687255859375`)."""
    for digits in range(1, 10):
        text = f"{v:.{digits}g}"
        try:
            if struct.unpack("<f", struct.pack("<f", float(text)))[0] == v:
                return float(text)
        except OverflowError:
            continue
    return v


def _value(v: float):
    """NaN (no value) is JSON's null; a number is the f32's shortest decimal."""
    return _f32(v) if math.isfinite(v) else None


def _point(p):
    values = [float(c) for c in p]
    return None if any(not math.isfinite(c) for c in values) else [_f32(c) for c in values]


def to_json(p: SimulationParameters) -> dict:
    """The contract-3 JSON object of a sample (docs/contracts.md, contract 3)."""
    garment_id = bytes(p.garment_id).split(b"\0", 1)[0].decode("utf-8", "replace")
    capsules = []
    for i, (bone, start, end) in enumerate(BONES):
        c = p.capsules[i]
        present = all(
            math.isfinite(v)
            for v in [*c.start_mm, c.start_radius_mm, *c.end_mm, c.end_radius_mm]
        )
        capsules.append(
            {
                "bone": bone,
                "start_joint": start,
                "end_joint": end,
                "start_mm": _point(c.start_mm) if present else None,
                "start_radius_mm": _value(c.start_radius_mm) if present else None,
                "end_mm": _point(c.end_mm) if present else None,
                "end_radius_mm": _value(c.end_radius_mm) if present else None,
            }
        )
    result = {
        "format": PARAMETERS_FORMAT,
        "version": p.version,
        "subject": p.subject,
        "session": p.session,
        "window": {
            "index": p.window,
            "first_timestamp_us": p.first_timestamp_us,
            "last_timestamp_us": p.last_timestamp_us,
            "frames_used": p.frames_used,
            "frames_rejected": p.frames_rejected,
        },
        "body": {k: _value(p.body_mm[i]) for i, k in enumerate(MEASURES)},
        "spheres": [
            {
                "joint": joint,
                "center_mm": _point(p.spheres[i].center_mm),
                "radius_mm": _value(p.spheres[i].radius_mm),
                "radius_stddev_mm": _value(p.spheres[i].radius_stddev_mm),
                "frames_used": p.spheres[i].frames_used,
            }
            for i, joint in enumerate(JOINTS)
        ],
        "scale": {
            "avatar": [_value(v) for v in p.avatar_scale],
            "garment": [_value(v) for v in p.garment_scale],
            "garment_id": garment_id,
        },
        "stddev": {k: _value(p.body_stddev_mm[i]) for i, k in enumerate(MEASURES)},
        "capsules": capsules,
    }
    # The recommended size: absent when none was chosen (garment_cut 0).
    if p.garment_cut in GARMENT_CUTS:
        result["scale"]["size"] = {
            "size": bytes(p.garment_size).split(b"\0", 1)[0].decode("utf-8", "replace"),
            "cut": GARMENT_CUTS[p.garment_cut],
            "margin": _value(p.garment_size_margin),
        }
    # The floor the heights were measured from: absent when there was none.
    if p.floor_source in FLOOR_SOURCES:
        result["floor"] = {
            "point_mm": [_f32(float(c)) for c in p.floor_point_mm],
            "normal": [_f32(float(c)) for c in p.floor_normal],
            "source": FLOOR_SOURCES[p.floor_source],
        }
    return result
