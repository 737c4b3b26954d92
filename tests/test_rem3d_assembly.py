"""rem3d assembly: placement, overlap pruning with known answers, and the pybullet body."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from envs.rem3d.assembly import GAP, RECT_SIZE, SERVO_LENGTH, SITE_GEOMETRY, SPAWN_CLEARANCE, assemble
from envs.rem3d.design import MAX_MODULES, SITES, random_design
from envs.rem3d.problem import Rem3DProblem

STEP = RECT_SIZE + GAP  # centre to centre of two cubes face to face
HEIGHT = RECT_SIZE / 2 + SPAWN_CLEARANCE  # a cube root's centre above the plane


def module(kind: str, rotation: int = 0, **children):
    return {"module": kind, "rotation": rotation, "children": children}


def centres(design) -> list[tuple[float, ...]]:
    return [tuple(np.round(link.box[0], 9)) for link in assemble(design).links]


def test_site_geometry_follows_the_site_order():
    assert {kind: tuple(sites) for kind, sites in SITE_GEOMETRY.items()} == SITES


def test_faces_that_touch_across_the_gap_do_not_count_as_overlap():
    design = module("rect", front=module("rect", front=module("rect", front=module("rect"))))
    assembly = assemble(design)
    assert assembly.pruned == 0 and assembly.body == design
    assert centres(design) == [(round(i * STEP, 9), 0.0, round(HEIGHT, 9)) for i in range(4)]


def test_a_module_below_the_plane_is_removed_with_its_subtree():
    design = module("rect", bottom=module("rect", front=module("servo")), top=module("rect"))
    assembly = assemble(design)
    assert assembly.pruned == 2
    assert assembly.body == module("rect", top=module("rect"))
    assert centres(design) == [(0.0, 0.0, round(HEIGHT, 9)), (0.0, 0.0, round(HEIGHT + STEP, 9))]


def test_a_module_overlapping_an_earlier_one_is_removed_with_its_subtree():
    # Breadth first: root, A (front), C (left), then B (A's left) at (STEP, STEP);
    # C is turned a quarter to the left, so its right site faces +x and D would
    # land on B's place: D and its child E are left out, B stays.
    b = module("rect")
    d = module("rect", front=module("servo"))
    design = module("rect", front=module("rect", left=b), left=module("rect", right=d))
    assembly = assemble(design)
    assert assembly.pruned == 2
    assert assembly.body == module("rect", front=module("rect", left=module("rect")), left=module("rect"))
    h = round(HEIGHT, 9)
    # links come depth first (root, A, B, C), as pybullet numbers them
    s = round(STEP, 9)
    assert centres(design) == [(0.0, 0.0, h), (s, 0.0, h), (s, s, h), (0.0, s, h)]


def test_servo_links_and_joint_axis():
    design = module("rect", front=module("servo"), left=module("servo", 1))
    links = assemble(design).links
    assert [link.shape for link in links] == ["rect", "servo_base", "servo_arm", "servo_base", "servo_arm"]
    assert [link.revolute for link in links] == [False, False, True, False, True]
    pivot = RECT_SIZE / 2 + GAP + SERVO_LENGTH / 2
    np.testing.assert_allclose(links[2].world_position, [pivot, 0.0, HEIGHT])
    np.testing.assert_allclose(links[2].box[0], [pivot + SERVO_LENGTH / 4, 0.0, HEIGHT])
    np.testing.assert_array_equal(links[2].world_rotation[:, 2], [0, 0, 1])  # front servo bends sideways
    np.testing.assert_array_equal(np.abs(links[4].world_rotation[:, 2]), [1, 0, 0])  # turned: bends up and down


def test_a_rotation_changes_the_geometry():
    upright = module("rect", 0, top=module("rect"), front=module("servo"))
    turned = module("rect", 1, top=module("rect"), front=module("servo"))
    h = round(HEIGHT, 9)
    assert centres(upright)[-1] == (0.0, 0.0, round(HEIGHT + STEP, 9))
    assert centres(turned)[-1] == (0.0, round(-STEP, 9), h)  # a quarter turn about x takes +z to -y
    assert assemble(upright).signature() != assemble(turned).signature()


def test_signature_sees_bodies_not_genomes():
    base = module("rect", front=module("servo", front=module("rect")))
    same = [
        module("rect", front=module("servo", front=module("rect", 2))),  # a leaf cube turned on its axis
        module("rect", front=module("servo", front=module("rect")), bottom=module("rect")),  # pruned by the plane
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
    assert robot.joints == [i - 1 for i in assembly.joints] and len(robot.joints) == 5
    position, orientation = pb.getBasePositionAndOrientation(robot.body, physicsClientId=robot.client)
    poses = [(position, orientation)] + [
        pb.getLinkState(robot.body, j, computeForwardKinematics=True, physicsClientId=robot.client)[:2]
        for j in range(len(assembly.links) - 1)
    ]
    for link, (com, quaternion) in zip(assembly.links, poses):
        np.testing.assert_allclose(com, link.box[0], atol=1e-9)
        rotation = np.reshape(pb.getMatrixFromQuaternion(quaternion), (3, 3))
        np.testing.assert_allclose(rotation, link.world_rotation, atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_twenty_module_designs_assemble_into_one_multibody(seed):
    design = random_design(np.random.default_rng(seed), MAX_MODULES)
    problem = Rem3DProblem()
    assembly = problem.assemble(design)
    assert assembly.modules + assembly.pruned == MAX_MODULES
    robot = problem.build_robot(design)
    assert pb.getNumJoints(robot.body, physicsClientId=robot.client) == len(assembly.links) - 1
    assert problem.complexity(design).value == len(robot.joints)
    assert problem.complexity(design).detail == {"nodes": MAX_MODULES, "modules": assembly.modules}


def test_servos_are_numbered_breadth_first_although_links_are_depth_first():
    # Breadth first the left servo (depth 1) comes before the one on the front cube (depth 2);
    # depth first its links come after.
    design = module("rect", front=module("rect", front=module("servo")), left=module("servo"))
    assembly = assemble(design)
    first, second = (assembly.links[j].world_position for j in assembly.joints)
    assert first[1] > 0.0 and first[0] == 0.0  # the left servo
    assert second[0] > STEP and second[1] == 0.0  # the front one
    assert assembly.joints[0] > assembly.joints[1]
