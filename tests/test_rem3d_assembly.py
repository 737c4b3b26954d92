"""rem3d assembly: the study's gym-rem 3D geometry, overlap pruning with known answers, and the pybullet body.

Expected numbers are the study's (gym_rem/morph/three/rect.py, servo.py,
gym_rem/morph/module.py, gym_rem/utils/body.py, assets/*.urdf), worked out
by hand and checked against its env (benchmarks/rem3d_reference.py).
"""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from coopt.envs.rem3d.assembly import SITE_DIRECTIONS, assemble
from coopt.envs.rem3d.design import MAX_MODULES, SITES, random_design
from coopt.envs.rem3d.problem import Rem3DProblem

HEIGHT = 0.061 / 2 + 0.002  # rect.py:75: the root's centre
SPACING = 2 * 0.061 / 2  # body.py:66: a link sits at twice its parent's 0.0305 m site offset
JOINT = 0.02  # Servo.urdf joint origin -0.02, body.py:49 negates it


def module(kind: str, rotation: int = 0, **children):
    return {"module": kind, "rotation": rotation, "children": children}


def positions(design) -> list[tuple[float, ...]]:
    return [tuple(np.round(link.world_position, 9) + 0.0) for link in assemble(design).links]


def axes(design) -> list[tuple[int, ...]]:
    return [
        tuple(np.abs(np.rint(link.world_rotation[:, 2])).astype(int))
        for link in assemble(design).links
        if link.revolute
    ]


def test_sites_are_the_studys_connections_in_its_order():
    # rect.py:54-60 x_plus, y_plus, x_minus, y_minus, z_plus; servo.py:152-156 z_plus, z_minus, x_plus
    assert {kind: tuple(sites) for kind, sites in SITE_DIRECTIONS.items()} == SITES
    assert [tuple(v) for v in SITE_DIRECTIONS["rect"].values()] == [
        (1, 0, 0),
        (0, 1, 0),
        (-1, 0, 0),
        (0, -1, 0),
        (0, 0, 1),
    ]
    assert [tuple(v) for v in SITE_DIRECTIONS["servo"].values()] == [(0, 0, 1), (0, 0, -1), (1, 0, 0)]


def test_root_cube_has_four_sides_and_top_and_turns_about_the_vertical():
    h = round(HEIGHT, 9)
    design = module(
        "rect", front=module("rect"), left=module("rect"), back=module("rect"), right=module("rect"), top=module("rect")
    )
    assert assemble(design).pruned == 0
    s = round(SPACING, 9)
    assert positions(design) == [
        (0.0, 0.0, h),
        (s, 0.0, h),
        (0.0, s, h),
        (-s, 0.0, h),
        (0.0, -s, h),
        (0.0, 0.0, round(HEIGHT + SPACING, 9)),
    ]
    # rect.py:70-72: the root turns about (0, 0, -1); a quarter turn takes its front to -y
    assert positions(module("rect", 1, front=module("rect")))[-1] == (0.0, -s, h)


def test_servo_is_plate_then_body_with_the_joint_through_the_body():
    # Servo.urdf: plate 0.061 x 0.055 x 0.055, body 0.055 x 0.061 x 0.061; the study's env puts
    # them 0.061 and 0.081 m from the root's centre, and a cube on the servo's front 0.142 m.
    design = module("rect", front=module("servo", front=module("rect")))
    assembly = assemble(design)
    assert [link.shape for link in assembly.links] == ["rect", "servo_plate", "servo_body", "rect"]
    assert [link.revolute for link in assembly.links] == [False, False, True, False]
    h = round(HEIGHT, 9)
    assert positions(design) == [(0.0, 0.0, h), (0.061, 0.0, h), (0.081, 0.0, h), (0.142, 0.0, h)]
    half = [tuple(np.round(link.box[1], 9)) for link in assembly.links]
    assert half == [(0.0305,) * 3, (0.0305, 0.0275, 0.0275), (0.0275, 0.0305, 0.0305), (0.0305,) * 3]


def test_joint_axes_follow_the_studys_orientation_rule():
    assert axes(module("rect", front=module("servo"))) == [(0, 0, 1)]  # a rotation-0 servo on the side swings sideways
    assert axes(module("rect", front=module("servo", 1))) == [(0, 1, 0)]  # a quarter turn about its -x
    # module.py:418-441: on a cube that sits on the root's top, the left servo's axis is vertical
    assert axes(module("rect", top=module("rect", left=module("servo")))) == [(0, 0, 1)]


def test_the_opposite_case_turns_about_the_studys_float_residue():
    # Root turned a quarter: its back faces +y and a servo there meets the opposite case of
    # module.py:428-439; the study's floats make |x| (6e-17) > |z| (0), so it flips about x.
    design = module("rect", 1, back=module("servo", 1, top=module("rect")))
    h = round(HEIGHT, 9)
    assert positions(design)[-1] == (0.061, 0.081, h)  # the study's env puts the top cube at +x


def test_a_module_below_the_plane_is_removed_with_its_subtree():
    # A cube on the root's front has its own front (x_plus) pointing down.
    design = module("rect", front=module("rect", front=module("rect", top=module("servo"))))
    assembly = assemble(design)
    assert assembly.pruned == 2 and assembly.body == module("rect", front=module("rect"))


def test_a_module_overlapping_an_earlier_one_is_removed_with_its_subtree():
    # Breadth first: root, A (front), C (left), then B (A's left) and D (C's front) both at
    # (0.061, 0.061): D and its child are left out, B stays.
    design = module(
        "rect",
        front=module("rect", left=module("rect")),
        left=module("rect", front=module("rect", top=module("servo"))),
    )
    assembly = assemble(design)
    assert assembly.pruned == 2
    assert assembly.body == module("rect", front=module("rect", left=module("rect")), left=module("rect"))


def test_signature_sees_bodies_not_genomes():
    base = module("rect", front=module("servo", front=module("rect")))
    same = [
        module("rect", front=module("servo", front=module("rect", 2))),  # a leaf cube turned on its axis
        module("rect", front=module("servo", front=module("rect"), bottom=module("rect"))),  # pruned by the plane
    ]
    different = [
        module("rect", front=module("servo", 1, front=module("rect"))),  # the joint turned
        module("rect", front=module("servo", top=module("rect"))),  # the cube moved
        module("rect", front=module("servo", front=module("servo"))),  # a servo instead of a cube
    ]
    signature = assemble(base).signature()
    assert all(assemble(d).signature() == signature for d in same)
    assert all(assemble(d).signature() != signature for d in different)


def test_pybullet_body_matches_the_assembly():
    design = module(
        "rect",
        front=module("servo", 1, top=module("rect", 3, left=module("servo", 2))),
        left=module("servo", 3, front=module("rect", 1, right=module("servo"))),
        top=module("servo", 2, bottom=module("rect")),
    )
    problem = Rem3DProblem()
    assembly = problem.assemble(design)
    robot = problem.build_robot(design)
    assert pb.getNumJoints(robot.body, physicsClientId=robot.client) == len(assembly.links) - 1
    assert robot.joints == [i - 1 for i in assembly.joints] and len(robot.joints) == len(assembly.rows) == 4
    position, orientation = pb.getBasePositionAndOrientation(robot.body, physicsClientId=robot.client)
    poses = [(position, orientation)] + [
        pb.getLinkState(robot.body, j, computeForwardKinematics=True, physicsClientId=robot.client)[:2]
        for j in range(len(assembly.links) - 1)
    ]
    for link, (com, quaternion) in zip(assembly.links, poses):
        np.testing.assert_allclose(com, link.world_position, atol=1e-9)
        rotation = np.reshape(pb.getMatrixFromQuaternion(quaternion), (3, 3))
        np.testing.assert_allclose(rotation, link.world_rotation, atol=1e-9)
    # body.py:151-165 sets friction on lid 0..n-1: the links get the URDFs' 0.9, the base keeps 0.5
    frictions = [
        pb.getDynamicsInfo(robot.body, j, physicsClientId=robot.client)[1] for j in range(-1, len(assembly.links) - 1)
    ]
    assert frictions == [0.5] + [0.9] * (len(assembly.links) - 1)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_twenty_module_designs_assemble_into_one_multibody(seed):
    design = random_design(np.random.default_rng(seed), MAX_MODULES)
    problem = Rem3DProblem()
    assembly = problem.assemble(design)
    assert assembly.modules + assembly.pruned == MAX_MODULES
    robot = problem.build_robot(design)
    assert pb.getNumJoints(robot.body, physicsClientId=robot.client) == len(assembly.links) - 1
    assert len(robot.joints) == len(assembly.rows)


def test_rows_pair_breadth_first_servos_with_depth_first_joints_as_the_study():
    # Genome depth first (eval.py:213-226): A (front) row 0, its child C row 1, B (left) row 2.
    # Kept breadth first (eval.py:376): A, B, C -> rows 0, 2, 1; joints in pybullet's
    # depth-first order are A's, C's, B's (abstract_three.py:213-216, 237): so B's row drives C.
    design = module("rect", front=module("servo", front=module("servo")), left=module("servo"))
    assembly = assemble(design)
    assert assembly.controller_rows == 3 and assembly.rows == (0, 2, 1)
    pivots = [tuple(np.round(assembly.links[j].world_position[:2], 3)) for j in assembly.joints]
    assert pivots == [(0.081, 0.0), (0.162, 0.0), (0.0, 0.081)]


def test_pruned_servos_keep_their_rows():
    # The servo on the front cube's front (which points down) is under the plane and pruned;
    # the genome still has three servos, the body two.
    design = module("rect", front=module("rect", front=module("servo")), left=module("servo"), top=module("servo"))
    assembly = assemble(design)
    assert assembly.controller_rows == 3
    assert assembly.rows == (1, 2)  # depth first: front cube's servo 0, left 1, top 2; the first is pruned
