"""The simulated D435i's effects against closed forms."""

from dataclasses import replace

import numpy as np
import pytest

from pegbot.models.params import CameraIntrinsics
from pegbot.robot_io.sim.d435 import (
    AutoExposure,
    DepthAligner,
    depth_edges,
    image_flow_px_s,
    measure_depth,
    motion_blur,
    rolling_shutter,
    stereo_shadow,
)

BAND_TOL_PX = 1.0
RMS_TOL = 0.05  # relative, for 50,000 samples


@pytest.fixture
def depth_spec(params):
    return params.camera.depth


def test_min_z_per_profile_and_no_valid_depth_nearer(depth_spec, params):
    datasheet = {"424x240": 0.105, "480x270": 0.120, "640x360": 0.150, "640x480": 0.175, "848x480": 0.195}
    for profile, min_z in datasheet.items():
        spec = replace(depth_spec, profile=profile)
        assert spec.min_z == min_z
        w, h = spec.size
        z = np.linspace(0.05, 0.5, w * h).reshape(h, w)[:, ::1]
        z = np.sort(z, axis=1)  # smooth ramps: no edges, no shadow
        out = measure_depth(
            z, spec, params.camera.depth_max_m, np.random.default_rng(0).standard_normal(z.shape)
        )
        assert out[out > 0].min() >= min_z


def test_the_shadow_beside_a_near_object_is_as_wide_as_the_disparity_step(depth_spec):
    fx, b = depth_spec.intrinsics.fx, depth_spec.baseline_m
    z_near, z_far = 0.12, 0.30
    z = np.full((20, 400), z_far)
    z[:, 200:240] = z_near  # a post in front of a wall
    shadow = stereo_shadow(z, fx, b)
    cols = np.nonzero(shadow[10])[0]
    width = fx * b * (1 / z_near - 1 / z_far)  # the disparity step, px
    assert cols.max() == 199  # the band lies on the post's left (the right imager's blind side)
    assert len(cols) == pytest.approx(width, abs=BAND_TOL_PX)
    assert not shadow[:, 200:].any()


def test_depth_noise_grows_with_the_square_of_the_range(depth_spec, params):
    rng = np.random.default_rng(1)
    for z0 in (0.15, 0.3, 0.6):
        z = np.full((200, 250), z0)
        out = measure_depth(z, depth_spec, params.camera.depth_max_m, rng.standard_normal(z.shape))
        rms = np.sqrt(np.mean((out[out > 0] - z0) ** 2))
        want = z0**2 * depth_spec.subpixel / (depth_spec.intrinsics.fx * depth_spec.baseline_m)
        assert rms == pytest.approx(want, rel=RMS_TOL)


def test_depth_steps_have_no_depth(depth_spec):
    z = np.full((10, 10), 0.3)
    z[:, 5:] = 0.5
    edge = depth_edges(z, depth_spec.edge_jump_m)
    assert edge[:, 4].all() and edge[:, 5].all() and not edge[:, :4].any() and not edge[:, 6:].any()


def test_alignment_puts_a_plane_on_the_colour_pixels_with_the_parallax(depth_spec, params):
    dintr, cintr = depth_spec.intrinsics, params.camera.intrinsics
    z0 = 0.25
    # a wall at z0 with a square window (no surface) seen by the depth camera
    u, v = np.meshgrid(np.arange(dintr.width), np.arange(dintr.height))
    X = (u - dintr.cx) / dintr.fx * z0
    z_D = np.where(np.abs(X) < 0.02, 0.0, z0)
    aligned = DepthAligner(dintr, cintr, depth_spec.p_CD)(z_D)
    # where the window's left edge lands in colour: X_C = X_D + p_CD, at the same range
    uc, vc = np.meshgrid(np.arange(cintr.width), np.arange(cintr.height))
    X_C = (uc - cintr.cx) / cintr.fx * z0
    window_C = np.abs(X_C - depth_spec.p_CD[0]) < 0.02
    inside = window_C & (np.abs(X_C - depth_spec.p_CD[0]) < 0.018)
    outside = ~window_C & (np.abs(np.abs(X_C - depth_spec.p_CD[0]) - 0.02) > 0.002)
    in_view = (np.abs(X_C) < 0.2) & (np.abs((vc - cintr.cy) / cintr.fy * z0) < 0.1)
    assert np.all(aligned[inside & in_view] == 0)
    np.testing.assert_allclose(aligned[outside & in_view], z0)


def test_every_aligned_depth_is_the_depth_its_ray_lands_on(depth_spec, params, rng):
    """Each colour pixel given a range z has its ray at z land on a depth pixel measuring z
    (exactly), over a noisy scene with a step: recomputed pixel by pixel."""
    dintr, cintr = depth_spec.intrinsics, params.camera.intrinsics
    z = np.full((dintr.height, dintr.width), 0.32)
    z[60:130, 90:200] = 0.21  # a nearer box: occlusions and shadows at its edges
    z_D = measure_depth(z, depth_spec, params.camera.depth_max_m, rng.standard_normal(z.shape))
    aligned = DepthAligner(dintr, cintr, depth_spec.p_CD)(z_D)
    vc, uc = np.nonzero(aligned)
    assert uc.size > 0.8 * aligned.size
    zc = aligned[vc, uc]
    ud = np.rint(dintr.fx * (uc - cintr.cx) / cintr.fx + dintr.cx - dintr.fx * depth_spec.p_CD[0] / zc)
    vd = np.rint(dintr.fy * (vc - cintr.cy) / cintr.fy + dintr.cy - dintr.fy * depth_spec.p_CD[1] / zc)
    np.testing.assert_array_equal(z_D.astype(np.float32)[vd.astype(int), ud.astype(int)], zc)


@pytest.mark.parametrize("p_CD", [(0.015, 0.0, 0.0), (-0.01, 0.006, 0.0)])
def test_alignment_keeps_the_nearest_of_the_depths_landing_on_a_pixel(p_CD, rng):
    """Pixel by pixel, over every depth pixel: a colour pixel's depth is the nearest of the
    depths whose ray lands on it, none when no ray does (a small camera pair, a baseline
    along x, then one with a vertical part)."""
    depth = CameraIntrinsics(width=40, height=30, fx=36.0, fy=36.0, cx=19.5, cy=14.5)
    color = CameraIntrinsics(width=64, height=48, fx=55.0, fy=55.0, cx=31.5, cy=23.5)
    z_D = rng.uniform(0.2, 0.4, (30, 40)).astype(np.float32)
    z_D[8:20, 10:22] = 0.12  # a near box: its footprint covers the wall's beside it
    z_D[rng.random(z_D.shape) < 0.05] = 0.0  # no depth here and there
    aligned = DepthAligner(depth, color, p_CD)(z_D)
    ref = np.zeros((48, 64), np.float32)
    for v in range(48):
        for u in range(64):
            hit = []
            for z in np.unique(z_D[z_D > 0]):
                ud = round(depth.fx * (u - color.cx) / color.fx + depth.cx - depth.fx * p_CD[0] / float(z))
                vd = round(depth.fy * (v - color.cy) / color.fy + depth.cy - depth.fy * p_CD[1] / float(z))
                if 0 <= ud < 40 and 0 <= vd < 30 and z_D[vd, ud] == z:
                    hit.append(z)
            ref[v, u] = min(hit) if hit else 0.0
    np.testing.assert_array_equal(aligned, ref)
    assert (aligned == np.float32(0.12)).sum() > 0.5 * 12 * 12 * (55 / 36) ** 2


def test_auto_exposure_settles_on_the_target_then_adds_gain(params):
    spec = params.camera.color
    ae = AutoExposure(spec)
    e, g = ae.update(55.0)  # the first frame starts converged
    assert e * g / spec.nominal_exposure_s * 55.0 == pytest.approx(spec.target_grey)
    for _ in range(30):
        e, g = ae.update(1.0)  # a dark scene: longest exposure, then gain
    assert e == pytest.approx(spec.exposure_max_s) and g == pytest.approx(spec.gain_max)


def test_motion_blur_and_rolling_shutter_follow_the_image_motion(params):
    intr = params.camera.intrinsics
    flow = image_flow_px_s(np.array([0.25, 0.0, 0.0]), np.zeros(3), 0.25, intr)
    assert flow == pytest.approx([-intr.fx, 0.0])  # 0.25 m/s sideways at 0.25 m: fx px/s
    img = np.zeros((101, 101), np.float32)
    img[:, 50] = 1.0
    streak = flow * 0.01  # a 10 ms exposure: about 6 px
    blurred = motion_blur(img, streak)
    row = blurred[50]
    assert np.count_nonzero(row > 1e-6) == pytest.approx(abs(streak[0]), abs=2)
    assert row.sum() == pytest.approx(1.0, rel=1e-5)
    sheared = rolling_shutter(img, np.array([1000.0, 0.0]), 0.02)
    top, bottom = np.argmax(sheared[5]), np.argmax(sheared[95])
    assert bottom - top == pytest.approx(1000.0 * 0.02 * 90 / 101, abs=1.5)


def test_the_effects_write_into_the_arrays_given_as_they_return_them(depth_spec, params, rng):
    dintr, cintr = depth_spec.intrinsics, params.camera.intrinsics
    z = np.full((dintr.height, dintr.width), 0.32)
    z[60:130, 90:200] = 0.21
    z_D = measure_depth(z, depth_spec, params.camera.depth_max_m, rng.standard_normal(z.shape))
    aligner = DepthAligner(dintr, cintr, depth_spec.p_CD)
    out = np.full((cintr.height, cintr.width), -1.0, np.float32)
    assert aligner(z_D, out=out) is out
    np.testing.assert_array_equal(out, aligner(z_D))
    with pytest.raises(ValueError, match="C-contiguous float32"):
        aligner(z_D, out=np.empty((cintr.width, cintr.height), np.float32).T)
    img = rng.uniform(0, 255, (48, 64, 3)).astype(np.float32)
    buf = np.empty_like(img)
    assert motion_blur(img, np.array([3.2, -1.1]), out=buf) is buf
    np.testing.assert_array_equal(buf, motion_blur(img, np.array([3.2, -1.1])))
    assert motion_blur(img, np.array([0.9, 0.0]), out=buf) is img  # under a pixel: unchanged
    buf = np.empty_like(img)
    assert rolling_shutter(img, np.array([800.0, 90.0]), 0.02, out=buf) is buf
    np.testing.assert_array_equal(buf, rolling_shutter(img, np.array([800.0, 90.0]), 0.02))


@pytest.mark.slow
def test_render_json_names_the_profile_and_no_depth_is_nearer_than_min_z(tmp_path, params):
    import json

    import cv2

    from tests.conftest import run_pegbot

    r = run_pegbot("render", "--out", tmp_path, "--json", timeout=300)
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["depth_profile"] == params.camera.depth.profile
    assert data["depth_min_m"] == params.camera.depth.min_z
    depth_mm = cv2.imread(data["depth"], cv2.IMREAD_UNCHANGED)
    assert depth_mm.dtype == np.uint16 and (depth_mm == 0).any()
    assert depth_mm[depth_mm > 0].min() >= round(1000 * data["depth_min_m"])
    assert cv2.imread(data["color"]).shape == (
        params.camera.intrinsics.height,
        params.camera.intrinsics.width,
        3,
    )
    # the folder replays as one frame with its depth (`run --camera DIR`), not two frames
    from pegbot.perception.sources import FolderSource

    source = FolderSource(tmp_path)
    frame = source.read()
    assert len(source.items) == 1 and frame.depth_m is not None and source.read() is None


def _scene(rng, shape, spec, max_m):
    """True ranges (m, float32) of a tilted wall with posts in front, ranges at the stream's
    thresholds (Min-Z, the maximum), no surface (inf, 0, NaN) in places."""
    h, w = shape
    v, u = np.mgrid[0:h, 0:w]
    z = (rng.uniform(0.15, 0.5) + rng.uniform(-4e-4, 4e-4) * u + rng.uniform(-4e-4, 4e-4) * v).astype(
        np.float32
    )
    for _ in range(6):  # posts and boxes nearer, some within Min-Z
        r0, c0 = rng.integers(0, h - 20), rng.integers(0, w - 20)
        z[r0 : r0 + rng.integers(5, 80), c0 : c0 + rng.integers(5, 80)] = rng.uniform(0.05, 0.4)
    z[60:100, w // 2 - 60 : w // 2 - 20] = np.float32(spec.min_z)  # flat: no edges inside
    z[10:40, w // 2 :] = np.float32(max_m)  # to the edge: no nearer surface to its right
    k = rng.integers(0, z.size, 400)
    z.flat[k[:100]] = np.float32(spec.min_z)
    z.flat[k[100:200]] = np.float32(max_m)
    z.flat[k[200:250]] = np.inf
    z.flat[k[250:300]] = 0.0
    z.flat[k[300:320]] = np.nan
    z.flat[k[320:]] = np.float32(spec.min_z) + rng.uniform(-1e-3, 1e-3, 80).astype(np.float32)
    return z


@pytest.mark.parametrize("p_CD", [(-0.015, 0.0, 0.0), (-0.015, 0.004, 0.0)])
def test_the_compiled_depth_stream_is_measure_depth_then_the_aligner_bit_for_bit(depth_spec, params, p_CD):
    from pegbot.robot_io.sim.d435_kernel import DepthStream

    spec = replace(depth_spec, p_CD=p_CD)
    dintr, cintr, max_m = spec.intrinsics, params.camera.intrinsics, params.camera.depth_max_m
    rng = np.random.default_rng(7)
    stream, aligner = DepthStream(spec, cintr, max_m), DepthAligner(dintr, cintr, spec.p_CD)
    out = np.empty((cintr.height, cintr.width), np.float32)
    for k in range(6):  # the first without noise: ranges exactly at the thresholds
        z = _scene(rng, (dintr.height, dintr.width), spec, max_m)
        noise = rng.standard_normal(z.shape, dtype=np.float32) * np.float32(k > 0 and rng.uniform(0.5, 3))
        expected = aligner(measure_depth(z, spec, max_m, noise))
        assert 0 < np.count_nonzero(expected) < expected.size
        assert stream(z, noise, out) is out
        np.testing.assert_array_equal(out, expected)
