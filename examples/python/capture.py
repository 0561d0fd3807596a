#!/usr/bin/env python3
"""A capture program's side of fitroom's contract 1, in Python: what a NiTE2 or Azure
Kinect body-tracking script does, fed here from a contract-2 recording on disk.

Opens ``<root>/frames`` asking for no settings (so it works whether it starts before or
after a kiosk run with ``source.kind = "external"``), and for each frame of the recording
loans a slice of ``n + ceil(n / 2)`` ``u16`` elements, writes the ``FrameHeader`` user
header, the depth image and the packed label image in place, sends it, and notifies
``<root>/frames/ready``. Frames are paced at the recording's fps (``--fps`` overrides it);
after the last one it sends the end-of-stream frame (flag bit 0, empty payload), which ends
the open sessions as a replay's end does.

    python3 examples/python/capture.py RECORDING [--service-root fitroom] [--iceoryx2-prefix P]
"""

import argparse
import ctypes
import json
import math
import os
import sys
import time

import iceoryx2 as iox2
from PIL import Image

import fitroom_contract as fc



def unit(v: list) -> list:
    length = math.sqrt(sum(c * c for c in v))
    if not math.isfinite(length) or length <= 1e-6:
        raise SystemExit(f"frames.jsonl: a zero or non-finite floor normal or gravity {v}")
    return [c / length for c in v]


def set_floor(header, record: dict) -> None:
    """Contract 2's optional ``floor`` (a point and an upward normal) or ``gravity`` (down)
    into the header, with its flag; NaN and no flag when the frame has neither."""
    nan = float("nan")
    header.floor.point_mm[:] = [nan, nan, nan]
    header.floor.normal[:] = [nan, nan, nan]
    if "floor" in record:
        header.floor.point_mm[:] = record["floor"]["point"]
        header.floor.normal[:] = unit(record["floor"]["normal"])
        header.flags |= fc.FRAME_FLAG_FLOOR
    elif "gravity" in record:
        header.floor.normal[:] = [-c for c in unit(record["gravity"])]
        header.flags |= fc.FRAME_FLAG_GRAVITY

def monotonic_ns() -> int:
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def read_png(path: str, mode: str, width: int, height: int) -> bytes:
    with Image.open(path) as image:
        if image.size != (width, height):
            raise SystemExit(f"{path}: {image.size}, camera.json says {(width, height)}")
        if mode == "depth":
            # 16-bit grayscale: Pillow's "I;16" is little-endian u16, the wire's order.
            if image.mode not in ("I;16", "I;16L"):
                raise SystemExit(f"{path}: mode {image.mode}, a depth PNG is 16-bit grayscale")
            return image.tobytes()
        if image.mode != "L":
            raise SystemExit(f"{path}: mode {image.mode}, a label PNG is 8-bit grayscale")
        return image.tobytes()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("recording", help="a contract-2 recording directory (fitroom record)")
    parser.add_argument("--service-root", default="fitroom", help="the kiosk's ipc.service-root")
    parser.add_argument("--iceoryx2-prefix", default="", help="the kiosk's ipc.iceoryx2-prefix")
    parser.add_argument("--fps", type=float, default=0.0, help="pace (default: the recording's)")
    parser.add_argument("--source-id", type=int, default=0, help="the header's source_id")
    parser.add_argument(
        "--linger-s", type=float, default=2.0, help="seconds to stay after the last frame"
    )
    args = parser.parse_args()

    with open(os.path.join(args.recording, "camera.json")) as f:
        camera = json.load(f)
    width, height = camera["width"], camera["height"]
    n = width * height
    length = fc.frame_payload_len(width, height)
    intrinsics = fc.CameraIntrinsics(
        width, height, camera["fx"], camera["fy"], camera["cx"], camera["cy"]
    )
    period_s = 1.0 / (args.fps or camera["fps"])

    node = fc.node(args.iceoryx2_prefix)
    name = f"{args.service_root}/frames"
    service = (
        node.service_builder(iox2.ServiceName.new(name))
        .publish_subscribe(iox2.Slice[ctypes.c_uint16])
        .user_header(fc.FrameHeader)
        .open_or_create()
    )
    publisher = service.publisher_builder().initial_max_slice_len(length).create()
    ready = (
        node.service_builder(iox2.ServiceName.new(name + "/ready"))
        .event()
        .open_or_create()
        .notifier_builder()
        .create()
    )
    print(f"capture: publishing {args.recording} on {name}", file=sys.stderr, flush=True)

    frame_id = 0
    next_at = time.monotonic()
    with open(os.path.join(args.recording, "frames.jsonl")) as frames:
        for line in frames:
            if not line.strip():
                continue
            record = json.loads(line)
            depth = read_png(os.path.join(args.recording, record["depth"]), "depth", width, height)
            labels = read_png(os.path.join(args.recording, record["labels"]), "labels", width, height)
            header = fc.FrameHeader()
            header.frame_id = frame_id
            header.timestamp_us = record["timestamp_us"]
            header.intrinsics = intrinsics
            header.depth_unit_mm = camera["depth_unit_mm"]
            header.subject = record["subject"]
            header.source_id = args.source_id
            set_floor(header, record)
            for i, joint in enumerate(record["joints"]):
                if joint["name"] != fc.JOINTS[i]:
                    raise SystemExit(f"frames.jsonl: joint {i} is {joint['name']}, not {fc.JOINTS[i]}")
                header.joints[i].position_mm[:] = [joint["x"], joint["y"], joint["z"]]
                header.joints[i].confidence = joint["confidence"]

            time.sleep(max(0.0, next_at - time.monotonic()))
            next_at += period_s
            sample = publisher.loan_slice_uninit(length)
            base = sample.payload_ptr
            ctypes.memmove(base, depth, 2 * n)
            ctypes.memmove(base + 2 * n, labels, n)
            if n % 2:
                ctypes.memset(base + 3 * n, 0, 1)  # the last label element's second byte
            # Capture: the frame is complete in shared memory (contract 1).
            header.capture_monotonic_ns = monotonic_ns()
            header.publish_monotonic_ns = monotonic_ns()
            ctypes.memmove(sample.user_header_ptr, ctypes.byref(header), ctypes.sizeof(header))
            sample.assume_init().send()
            ready.notify()
            frame_id += 1

    end = fc.FrameHeader()
    end.frame_id = frame_id
    end.flags = fc.FRAME_FLAG_END_OF_STREAM
    end.intrinsics = intrinsics
    end.depth_unit_mm = camera["depth_unit_mm"]
    sample = publisher.loan_slice_uninit(0)
    ctypes.memmove(sample.user_header_ptr, ctypes.byref(end), ctypes.sizeof(end))
    sample.assume_init().send()
    ready.notify()
    print(f"capture: sent {frame_id} frames and the end of stream", file=sys.stderr, flush=True)
    # The frames live in this publisher's shared memory: stay a moment so the processor
    # takes the last ones before they go with it.
    time.sleep(args.linger_s)
    return 0


if __name__ == "__main__":
    sys.exit(main())
