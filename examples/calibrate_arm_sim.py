"""Calibrate a simulated robot built with errors (joint offsets, a camera bracket off the
drawing) and compare what the calibration found with the truth; the calibration file it
writes is what `pegbot sim --calibration FILE` and the real robot's commands read.

Units: rad (degrees in the printout), m.

    python examples/calibrate_arm_sim.py [--offsets-deg D D D D] [--seed N] [--out calibration.toml]
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from pegbot.calibration.procedure import calibrate_arm, sim_calibration_scenario
from pegbot.models import load_robot_params
from pegbot.models.calibration import write_calibration
from pegbot.models.charuco import load_charuco
from pegbot.models.scenario import Scenario
from pegbot.planning.exceptions import CalibrationError
from pegbot.stations import open_station


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--offsets-deg", nargs=4, type=float, default=[5.0, -4.0, 6.0, -3.0], help="the joints' errors (deg)"
    )
    ap.add_argument(
        "--camera-offset", nargs=3, type=float, default=[0.003, -0.002, 0.002], help="the mount's (m)"
    )
    ap.add_argument(
        "--camera-rotation", nargs=3, type=float, default=[0.03, -0.02, 0.01], help="the mount's (rad)"
    )
    ap.add_argument("--seed", type=int, default=0, help="seed of the candidate poses (integer)")
    ap.add_argument("--out", help="write the calibration file there")
    args = ap.parse_args(argv)
    params = load_robot_params()
    truth = Scenario(
        joint_offsets=tuple(math.radians(d) for d in args.offsets_deg),
        camera_offset=tuple(args.camera_offset),
        camera_rotation=tuple(args.camera_rotation),
    )
    spec = load_charuco()
    try:
        with open_station(params, "sim", scenario=sim_calibration_scenario(truth), charuco=spec) as station:
            run = calibrate_arm(station, params, spec)
    except CalibrationError as e:
        print(f"calibration failed: {e}", file=sys.stderr)
        return 1
    r = run.result
    print(
        f"{r.views} views, {r.corners} corners, {r.residual_px:.2f} px RMS, {run.sim_time_s:.1f} s simulated"
    )
    rows = [
        ("joint offsets (deg)", np.degrees(r.joint_offsets_rad), np.degrees(truth.joint_offsets)),
        ("camera offset (mm)", 1000 * r.camera_offset_m, 1000 * np.array(truth.camera_offset)),
        ("camera rotation (deg)", np.degrees(r.camera_rotation_rad), np.degrees(truth.camera_rotation)),
    ]
    for name, est, true in rows:
        print(f"  {name:22s} found {np.round(est, 3).tolist()}  truth {np.round(true, 3).tolist()}")
    print(
        f"  PCA9685 oscillator     found {r.oscillator_scale:.4f}  truth {truth.flaws.oscillator_scale:.4f}"
    )
    if args.out:
        write_calibration(
            args.out, run.overlay, {"method": "arm", "views": r.views, "residual_px": r.residual_px}
        )
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
