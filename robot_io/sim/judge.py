"""The judge of a simulated run: the simulator's truth, read beside the station and never
through the station interface, so the mission never sees it. Lengths in m, forces in N."""

from __future__ import annotations

import numpy as np

from pegbot.robot_io.sim.station import SimulatedStation


class SimJudge:
    """The judge's truth, read from the simulator beside the station (never through the
    station interface): contacts between the arm and the world after every wait (the bodies
    and their collision geometries, e.g. "pegbot_arm::peg" / "board::wall_07"), and the
    peg's tip in the hole's frame H."""

    def __init__(self, station: SimulatedStation):
        self.station = station
        self.sim = station.sim_station
        plant = self.sim.plant
        self._pc = plant.GetMyContextFromRoot(station.context)
        arm = plant.GetModelInstanceByName("pegbot_arm")
        self._arm_bodies = {int(i) for i in plant.GetBodyIndices(arm)}
        self._geometry_name = station.sim_station.scene_graph.model_inspector().GetName
        self.contacts: list[dict] = []

    def watch_contacts(self) -> None:
        """Record contacts after every wait of the station from now on."""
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

    def tool_tip_in_H(self) -> np.ndarray:
        """The peg's tip in the hole's frame H (m): z along the axis (depth), x, y lateral."""
        X_WE = self.sim.X_WE_true(self.station.context)
        ox, oy = self.station.params.tool.p_ET
        p_WT = X_WE @ np.array([ox, oy, 0.0, 1.0])
        return (np.linalg.inv(self.station.scenario.X_WH()) @ p_WT)[:3]
