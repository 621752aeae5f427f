"""`ArmDesign`: an arm of the packaged kind from its link lengths. With the packaged lengths
its links weigh what the packaged URDF's do, where they do; for other lengths Drake's FK of
its URDF is the DH table it was made from, and its inertias are physical."""

import numpy as np
import pytest
from pydrake.multibody.tree import SpatialInertia

from pegbot.models import load_robot_params
from pegbot.models.arm_design import ArmDesign, write_arm
from pegbot.models.exceptions import ParameterError
from pegbot.models.plant import build_arm_plant
from pegbot.planning.kinematics import ArmKinematics

MASS_TOL_KG = 1e-9
COM_TOL_M = 1e-6
INERTIA_REL_TOL = 0.05  # the packaged inertias were rounded and its link 1 is its own
POSITION_TOL_M = 1e-9
SECOND_ARM_M = (0.12, 0.15, 0.09)


def _link_inertias(params):
    arm = build_arm_plant(params)
    out = {}
    for name in ("link2", "link3", "link4"):
        M: SpatialInertia = arm.plant.GetBodyByName(name).default_spatial_inertia()
        out[name] = (
            M.get_mass(),
            M.get_com(),
            M.CalcRotationalInertia().ShiftToCenterOfMass(M.get_mass(), M.get_com()),
        )
    return out


def test_the_packaged_lengths_make_the_packaged_links(params, tmp_path):
    toml, _ = write_arm(ArmDesign((0.1004, 0.170, 0.095)), tmp_path)
    made = load_robot_params(toml)
    assert made.dh == params.dh
    assert np.allclose(made.camera.p_EC, params.camera.p_EC, atol=1e-12)
    ours, theirs = _link_inertias(made), _link_inertias(params)
    for name in ours:
        (m, c, I), (m0, c0, I0) = ours[name], theirs[name]
        assert m == pytest.approx(m0, abs=MASS_TOL_KG), name
        assert np.allclose(c, c0, atol=COM_TOL_M), name
        assert np.allclose(I.CopyToFullMatrix3(), I0.CopyToFullMatrix3(), rtol=INERTIA_REL_TOL, atol=1e-7), (
            name
        )


def test_another_arms_urdf_is_its_dh_table_and_its_inertias_are_physical(tmp_path, rng):
    toml, _ = write_arm(ArmDesign(SECOND_ARM_M, link_mass_kg=(0.09, 0.1, 0.12)), tmp_path)
    params = load_robot_params(toml)
    assert params.dh.a[1:] == pytest.approx(SECOND_ARM_M, abs=1e-12)
    kin = ArmKinematics.from_params(params)
    arm = build_arm_plant(params)
    ctx = arm.plant.CreateDefaultContext()
    idx = arm.joint_position_indices()
    for q in rng.uniform(params.limits.lower, params.limits.upper, (50, 4)):
        qp = np.zeros(arm.plant.num_positions())
        qp[idx] = q
        arm.plant.SetPositions(ctx, qp)
        X = arm.plant.CalcRelativeTransform(ctx, arm.frame_B, arm.frame_E).GetAsMatrix4()
        assert np.abs(X - kin.fk(q)).max() < POSITION_TOL_M
    for name, (_, _, I) in _link_inertias(params).items():
        assert I.CouldBePhysicallyValid(), name
    masses = [m for m, _, _ in _link_inertias(params).values()]
    assert masses == pytest.approx([0.09, 0.1, 0.12], abs=MASS_TOL_KG)


def test_masses_scale_with_length_by_default():
    short, long = ArmDesign((0.1, 0.1, 0.08)), ArmDesign((0.2, 0.2, 0.16))
    assert long.mass_kg() > short.mass_kg()
    # twice the brackets' lengths, twice their mass (link 4's bracket stops where the peg starts)
    lengths = np.array(long.bracket_lengths()) / np.array(short.bracket_lengths())
    masses = np.array(long.bracket_masses()) / np.array(short.bracket_masses())
    assert masses == pytest.approx(lengths, rel=1e-12)
    assert lengths[:2] == pytest.approx([2.0, 2.0], rel=1e-12)


@pytest.mark.parametrize(
    "kwargs, key, words",
    [
        ({"a_m": (0.0, 0.15, 0.09)}, "a2", "positive"),
        ({"a_m": (0.12, -0.15, 0.09)}, "a3", "positive"),
        ({"a_m": (120.0, 150.0, 90.0)}, "a2", "metres?"),
        ({"a_m": (0.12, 0.15, 0.03)}, "a4", "peg"),
        ({"a_m": (0.12, 0.15, 0.09), "link_mass_kg": (0.05, 0.1, 0.12)}, "link_mass[2]", "carries"),
    ],
)
def test_lengths_that_cannot_be_an_arm_of_this_kind_are_refused(kwargs, key, words):
    with pytest.raises(ParameterError) as e:
        ArmDesign(**kwargs)
    assert e.value.key == key and words in str(e.value)
