"""The parts' kinds as plug-ins: a toy camera kind registered here (never named in
`pegbot.stations`) is what a station built for a robot naming it reads; an unknown kind is
refused with the known ones; the packaged kinds supply what their robot needs."""

import shutil

import numpy as np
import pytest

from pegbot.models import load_robot_params
from pegbot.models.params import DEFAULT_PARAMS_FILE
from pegbot.robot_io.exceptions import UnknownPartError
from pegbot.robot_io.parts import PartKind, part_kind, part_kinds, register_part, robot_parts, unregister_part
from pegbot.robot_io.sim.parts import SimCamera
from pegbot.robot_io.station import Frame
from pegbot.stations import open_station

TOY = "toy-rgb"


class ToySource:
    """A camera that sees a fixed pattern seeded by the station's time: no rendering."""

    frames_read = 0

    def __init__(self, world, simulator, context):
        self.context = context
        self.shape = (world.params.camera.intrinsics.height, world.params.camera.intrinsics.width)

    def pattern(self, t: float) -> np.ndarray:
        rng = np.random.default_rng(round(t * 1e3))
        return rng.integers(0, 256, (*self.shape, 3), dtype=np.uint8)

    def lazy_frame(self) -> Frame:
        ToySource.frames_read += 1
        t = self.context.get_time()
        return Frame(self.pattern(t), t, name=TOY)

    def close(self) -> None:
        pass


@pytest.fixture
def toy_robot(tmp_path):
    """The packaged robot's folder copied, its camera a toy kind registered for the test."""
    register_part(
        PartKind(
            TOY,
            "camera",
            "a test's camera: a seeded pattern",
            simulated=lambda world: SimCamera((), ToySource),
        )
    )
    folder = tmp_path / "toybot"
    shutil.copytree(DEFAULT_PARAMS_FILE.parent, folder)
    toml = folder / "robot.toml"
    text = toml.read_text()
    assert 'camera = "d435i"' in text
    toml.write_text(
        text.replace('camera = "d435i"', f'camera = "{TOY}"').replace('name = "tracked4r"', 'name = "toybot"')
    )
    yield load_robot_params(toml)
    unregister_part(TOY)


def test_a_registered_kind_is_what_the_station_reads(toy_robot):
    assert robot_parts(toy_robot)["camera"].name == TOY
    with open_station(toy_robot, "sim") as station:
        station.wait(0.1)
        frame = station.read_frame()
        assert frame.name == TOY and frame.depth_m is None
        source = ToySource.__new__(ToySource)
        source.shape = frame.color.shape[:2]
        assert np.array_equal(frame.color, source.pattern(station.time()))
        echo = station.command_echo()
        assert echo.units == "PCA9685 counts" and echo.raw.shape == (4,)


def test_the_station_closes_when_its_block_raises(toy_robot):
    handles = []
    with pytest.raises(RuntimeError, match="inside the block"):
        handle = open_station(toy_robot, "sim")
        handles.append(handle)
        with handle:
            raise RuntimeError("inside the block")
    assert handles[0]._closers == []  # everything it opened was released


def test_an_unknown_kind_is_refused_with_the_known_ones(tmp_path):
    folder = tmp_path / "oddbot"
    shutil.copytree(DEFAULT_PARAMS_FILE.parent, folder)
    toml = folder / "robot.toml"
    toml.write_text(toml.read_text().replace('base = "tracks-l298n"', 'base = "hovercraft"'))
    params = load_robot_params(toml)
    with pytest.raises(UnknownPartError) as e:
        open_station(params, "sim")
    assert e.value.name == "hovercraft" and e.value.role == "base" and "tracks-l298n" in e.value.known
    assert e.value.exit_status == 2


def test_a_kind_of_the_wrong_role_is_refused():
    with pytest.raises(UnknownPartError):
        part_kind("d435i", "base")


def test_the_packaged_kinds_supply_the_packaged_robot():
    kinds = robot_parts(load_robot_params())
    assert {k.role for k in kinds.values()} == {"actuators", "base", "camera"}
    assert set(kinds["actuators"].supplies()) == {"simulated", "driver", "emulator", "calibration"}
    assert "simulated" in kinds["camera"].supplies() and "driver" in kinds["camera"].supplies()
    assert [k.name for k in part_kinds("camera")] == sorted(k.name for k in part_kinds("camera"))


def test_a_second_kind_of_one_name_is_refused():
    with pytest.raises(ValueError, match="registered already"):
        register_part(PartKind("d435i", "camera", "another camera"))
