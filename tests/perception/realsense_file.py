"""A RealSense recording written without a camera: librealsense's software device fed
frames and recorded by its own recorder (.db3), as a D435i's pipeline would record them."""

from pathlib import Path

import numpy as np


def write_realsense_recording(path: Path, frames, fx: float, fy: float, cx: float, cy: float, unit_m=0.001):
    """Colour (H, W, 3) BGR and depth (H, W) uint16 counts of `unit_m` pairs into `path`."""
    import time

    import pyrealsense2 as rs

    h, w = frames[0][0].shape[:2]
    dev = rs.software_device()
    depth_sensor, color_sensor = dev.add_sensor("Depth"), dev.add_sensor("Color")
    intr = rs.intrinsics()
    intr.width, intr.height, intr.ppx, intr.ppy, intr.fx, intr.fy = w, h, cx, cy, fx, fy
    intr.model, intr.coeffs = rs.distortion.none, [0.0] * 5
    streams = []
    for uid, (kind, fmt, bpp) in enumerate(
        ((rs.stream.depth, rs.format.z16, 2), (rs.stream.color, rs.format.bgr8, 3))
    ):
        s = rs.video_stream()
        s.type, s.index, s.uid, s.width, s.height, s.fps, s.bpp, s.fmt, s.intrinsics = (
            kind,
            0,
            uid,
            w,
            h,
            30,
            bpp,
            fmt,
            intr,
        )
        streams.append(s)
    dp = depth_sensor.add_video_stream(streams[0])
    cp = color_sensor.add_video_stream(streams[1])
    depth_sensor.add_read_only_option(rs.option.depth_units, unit_m)
    identity = rs.extrinsics()
    identity.rotation, identity.translation = [1, 0, 0, 0, 1, 0, 0, 0, 1], [0, 0, 0]
    dp.register_extrinsics_to(cp, identity)
    dev.create_matcher(rs.matchers.dlr_c)
    recorder = rs.recorder(str(path), dev)
    queue = rs.frame_queue(len(frames) * 2 + 2)
    depth_sensor.open(dp)
    color_sensor.open(cp)
    depth_sensor.start(queue)
    color_sensor.start(queue)
    for i, (color, depth) in enumerate(frames):
        for sensor, profile, pixels, bpp in ((depth_sensor, dp, depth, 2), (color_sensor, cp, color, 3)):
            f = rs.software_video_frame()
            f.pixels, f.stride, f.bpp = np.ascontiguousarray(pixels), w * bpp, bpp
            f.timestamp, f.domain, f.frame_number = i * 1000 / 30, rs.timestamp_domain.system_time, i
            f.profile = profile.as_video_stream_profile()
            sensor.on_video_frame(f)
    time.sleep(0.3)
    for sensor in (depth_sensor, color_sensor):
        sensor.stop()
        sensor.close()
    del recorder
    return path
