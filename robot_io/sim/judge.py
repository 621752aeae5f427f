"""The judge of a simulated run: the simulator's truth, read beside the station and never
through the station interface, so the mission never sees it. Lengths in m, forces in N."""

from __future__ import annotations

import numpy as np

from pegbot.robot_io.sim.simulated import SimulatedStation


class SimJudge:
    """The judge's truth, read from the simulator beside the station (never through the
    station interface): contacts between the arm and the world after every wait (the bodies
    and their collision geometries, e.g. "pegbot_arm::peg" / "board::wall_07"), the peg's
    smallest gap to the hole's wall over those instants (`wall_gap_m`), and the peg's tip in
    the hole's frame H."""

    def __init__(self, station: SimulatedStation):
        self.station = station
        self.sim = station.world
        plant = self.sim.plant
        self._pc = plant.GetMyContextFromRoot(station.context)
        arm = plant.GetFrameByName(station.params.tool_frame).body().model_instance()  # the arm's URDF
        self._arm_bodies = {int(i) for i in plant.GetBodyIndices(arm)}
        self._geometry_name = station.world.scene_graph.model_inspector().GetName
        self.contacts: list[dict] = []
        self.wall_gap_m: float | None = None  # None until the peg's tip has been in the hole
        self._board = self.sim.board
        self._X_HW = np.linalg.inv(station.scenario.X_WH())  # the hole stands still: once
        self._clearance_m = self._board.clearance_m(station.params.tool.peg_radius_m)

    def watch_contacts(self) -> None:
        """Record contacts, and the peg's gap to the wall, after every wait of the station
        from now on."""
        self.station.listeners.append(self.record_contacts)

    def record_contacts(self) -> None:
        plant = self.sim.plant
        results = plant.get_contact_results_output_port().Eval(self._pc)
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            a, b = int(info.bodyA_index()), int(info.bodyB_index())
            if (a in self._arm_bodies) != (b in self._arm_bodies):
                force = float(np.linalg.norm(info.contact_force()))
                if force > 0.05:
                    names = sorted(plant.get_body(type(info.bodyA_index())(x)).name() for x in (a, b))
                    pair = info.point_pair()
                    geometries = sorted(self._geometry_name(g) for g in (pair.id_A, pair.id_B))
                    self.contacts.append(
                        {
                            "t": self.station.time(),
                            "bodies": names,
                            "geometries": geometries,
                            "force_n": force,
                        }
                    )
        gap = self.peg_wall_gap_m()
        if gap is not None and (self.wall_gap_m is None or gap < self.wall_gap_m):
            self.wall_gap_m = gap

    def peg_in_H(self) -> tuple[np.ndarray, np.ndarray]:
        """The peg's tip and root (where its length ends on the tool) in H (m)."""
        X_HE = self._X_HW @ self.sim.X_WE_true(self.station.context)
        ox, oy = self.station.params.tool.p_ET
        tip = X_HE @ np.array([ox, oy, 0.0, 1.0])
        root = tip[:3] - self.station.params.tool.peg_length_m * X_HE[:3, 0]
        return tip[:3], root

    def peg_wall_gap_m(self) -> float | None:
        """How far (m) the peg's axis, where it is inside the hole, is from touching the
        round hole's wall now: the clearance less the axis' largest distance from the
        hole's (negative: pressed into it); None when the tip is not in the hole (not within
        the hole's radius of its axis, between the mouth and the board's back)."""
        tip, root = self.peg_in_H()
        if not (0.0 < tip[2] <= self._board.thickness_m and np.hypot(*tip[:2]) < self._board.hole_radius_m):
            return None
        inside = root if root[2] >= 0.0 else tip + (root - tip) * (tip[2] / (tip[2] - root[2]))
        return self._clearance_m - max(float(np.hypot(*tip[:2])), float(np.hypot(*inside[:2])))

    def tool_tip_in_H(self) -> np.ndarray:
        """The peg's tip in the hole's frame H (m): z along the axis (depth), x, y lateral."""
        return self.peg_in_H()[0]
