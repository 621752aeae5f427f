"""Replay: a recording's frames fed again through the mission's own sighting
(`mission.sight_frame`: the detector, the hole from depth, carried into B with the angles
recorded) and its measure phase's estimate, compared with what the run recorded. On a
simulated run everything must come out the same to the last bit. Lengths in m, px, rad."""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

import numpy as np

from pegbot.exceptions import UsageError
from pegbot.mission.approach import hole_in_frame
from pegbot.mission.config import MissionConfig
from pegbot.mission.sighting import board_as_seen, hole_from_sightings, sight_frame
from pegbot.models import RobotParams
from pegbot.models.depth import z16_depth_m
from pegbot.perception.target import TargetDetector
from pegbot.planning.kinematics import ArmKinematics
from pegbot.recording import topics as T
from pegbot.recording.reader import Recording
from pegbot.recording.tap import RunRecorder, model_record
from pegbot.recording.writer import stamp_ns
from pegbot.robot_io.station import Frame
from pegbot.runlog import plain

COMPARED = ("found", "circles_px", "uv_px", "radii_px", "confidence", "p_B_m", "n_B", "offset_m")
VISUAL_KEYS = ("found", "circles_px", "uv_px", "radii_px", "confidence", "p_C_m", "n_C")
MODEL_TOL = 1e-12  # the replay's model must be the recording's within this (px, m, rad)


@dataclass
class ReplayResult:
    frames: int
    detections: int
    hole_B_m: list | None
    recorded_hole_B_m: list | None
    mismatches: list[dict] = field(default_factory=list)

    @property
    def same(self) -> bool:
        return not self.mismatches and self.hole_B_m == self.recorded_hole_B_m

    def to_json(self) -> dict:
        return {
            "frames": self.frames,
            "detections": self.detections,
            "hole_B_m": self.hole_B_m,
            "recorded_hole_B_m": self.recorded_hole_B_m,
            "same": self.same,
            "mismatches": self.mismatches[:10],
        }


def check_model(recorded: dict | None, params: RobotParams) -> None:
    """UsageError unless `params` sees as the recording's model did (intrinsics, camera
    mount, DH table), naming the first difference and the files it was recorded with."""
    if recorded is None:
        return
    ours = plain(model_record(params))
    for key in ("intrinsics", "X_EC", "dh", "depth_unit_m"):
        a, b = np.asarray(_values(recorded[key]), float), np.asarray(_values(ours[key]), float)
        if a.shape != b.shape or not np.allclose(a, b, rtol=0, atol=MODEL_TOL):
            raise UsageError(
                f"the recording was made with another model ({key} differs): replay it with "
                f"--params {recorded['params_file']}"
                + (
                    f" --calibration {recorded['calibration_file']}"
                    if recorded.get("calibration_file")
                    else ""
                )
            )


def _values(x):
    return list(x.values()) if isinstance(x, dict) else x


def replay(recording: Recording, params: RobotParams, config: MissionConfig | None = None) -> ReplayResult:
    """Every recorded sighting redone on its recorded frame; the last measure phase's
    estimate recomputed from them (m, in B)."""
    check_model(recording.model(), params)
    config = config or MissionConfig()
    kin = ArmKinematics.from_params(params)
    detector = TargetDetector()
    unit = params.camera.depth_unit_m
    detections = recording.json_records(T.DETECTIONS)
    by_ns: dict[int, list[dict]] = {}
    for d in detections:
        by_ns.setdefault(stamp_ns(d["frame_t"]), []).append(d)
    echo_t, echo_q = [], []
    for m in recording.messages((T.JOINT_STATES,)):
        echo_t.append(m.t)
        echo_q.append(np.asarray(m.msg.position, dtype=float))

    def echo_at(t: float) -> np.ndarray:
        i = max(0, bisect.bisect_right(echo_t, t + 1e-9) - 1)
        return echo_q[i]

    frames, mismatches, redone, scales = 0, [], {}, []
    for t_ns_s, color, counts in recording.frames():
        frames += 1
        for d in by_ns.get(stamp_ns(t_ns_s), []):
            depth = None if counts is None else z16_depth_m(counts, unit)
            frame = Frame(color, d["frame_t"], depth)
            if "p_C_m" in d:  # the visual approach's: the hole in the camera frame
                det, hole = hole_in_frame(frame, detector, params, board_as_seen(None, scales))
                again, m, keys = (
                    RunRecorder.visual_record(frame, det, hole, d["phase_index"]),
                    None,
                    VISUAL_KEYS,
                )
            else:
                q = np.asarray(d["q_rad"], float) if d["q_rad"] is not None else echo_at(d["frame_t"])
                det, m = sight_frame(frame, lambda q=q: q, detector, params, kin, config.min_confidence)
                if m is not None and m.print_scale is not None:  # as the mission learns the print
                    scales.append(m.print_scale)
                again = RunRecorder.sighting_record(frame, det, m, d["phase"], d["phase_index"])
                keys = COMPARED
            redone[id(d)] = (d, again, m)
            diff = [k for k in keys if plain(again[k]) != d[k]]
            if diff:
                mismatches.append({"frame_t": d["frame_t"], "phase": d["phase"], "differs": diff})
    missing = [d for d in detections if id(d) not in redone]
    for d in missing:
        mismatches.append({"frame_t": d["frame_t"], "phase": d["phase"], "differs": ["frame not recorded"]})
    return ReplayResult(
        frames=frames,
        detections=len(detections),
        hole_B_m=_measured(redone.values(), params),
        recorded_hole_B_m=_recorded_hole(recording),
        mismatches=mismatches,
    )


def _measured(redone, params: RobotParams) -> list | None:
    """The last measure phase's estimate from the replayed sightings (m, in B)."""
    measure = [(d["phase_index"], m) for d, _, m in redone if d["phase"] == "measure" and m is not None]
    if not measure:
        return None
    last = max(i for i, _ in measure)
    ms = [m for i, m in measure if i == last]
    hole, _ = hole_from_sightings([m.p_B for m in ms], [m.n_B for m in ms], params.base_control)
    return plain(hole.p_B)


def _recorded_hole(recording: Recording) -> list | None:
    ends = [
        r
        for r in recording.json_records(T.EVENTS)
        if r.get("event") == "phase_end" and r.get("phase") == "measure" and "p_B" in r
    ]
    return ends[-1]["p_B"] if ends else None
