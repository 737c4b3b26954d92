"""A frame of a gym-rem 2D world: its modules and the terrain, drawn with Pillow, the camera on the root.

What is drawn comes from the engine's own bodies, as they stand: each Box2D
fixture (a polygon's vertices through its body's transform, a circle's
centre and radius) or pymunk shape, so the picture is the simulated
geometry, not a redrawing of the design. The root module is red, the other
rectangles blue, circles amber, each circle with a spoke that shows it
turning; a dot marks every joint. The terrain is the problem's whole
polyline (upstream's BipedalWalker grass), filled below, with faint
vertical lines every metre behind it so that the camera's motion shows on
flat ground too. The camera follows the root across (it is at the frame's
centre) and the ground under it upwards (the frame's bottom is 1 m below
it, so the ground does not jump as the robot falls and bounces); the frame
is 10 m across.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk

from coopt.envs.rem2d.terrain import Terrain
from coopt.envs.render import Canvas

SPAN = 10.0  # metres across the frame
BELOW_GROUND = 1.0  # metres from the frame's bottom up to the ground under the root
SKY = (222, 234, 246)
MARKS = (204, 218, 234)
GROUND = (128, 166, 96)
GROUND_EDGE = (70, 104, 52)
ROOT = (210, 84, 64)
RECTANGLE = (84, 128, 204)
CIRCLE = (232, 172, 56)
OUTLINE = (34, 34, 40)
JOINT = (20, 20, 24)
JOINT_RADIUS = 0.05


@dataclass(frozen=True)
class Shape:
    """One module's shape in world coordinates: a polygon's ``vertices``, or a circle's ``centre``,
    ``radius`` and ``angle`` (its body's)."""

    vertices: tuple[tuple[float, float], ...] = ()
    centre: tuple[float, float] = (0.0, 0.0)
    radius: float = 0.0
    angle: float = 0.0


def box2d_shapes(world) -> tuple[list[Shape], list[tuple[float, float]]]:  # world: Box2DWorld
    """Every module's shape and every joint's world anchor, from the Box2D bodies and joints."""
    shapes = []
    for body in world.bodies:
        for fixture in body.fixtures:
            shape = fixture.shape
            if hasattr(shape, "vertices"):
                shapes.append(Shape(vertices=tuple(tuple(body.GetWorldPoint(v)) for v in shape.vertices)))
            else:
                centre = tuple(body.GetWorldPoint(shape.pos))
                shapes.append(Shape(centre=centre, radius=shape.radius, angle=body.angle))
    return shapes, [tuple(joint.anchorA) for joint in world.joints]


def pymunk_shapes(world) -> tuple[list[Shape], list[tuple[float, float]]]:  # world: World
    """Every module's shape and every joint's world anchor, from the pymunk bodies and pivots."""
    shapes = []
    for body in world.bodies:
        for shape in body.shapes:
            if isinstance(shape, pymunk.Poly):
                shapes.append(Shape(vertices=tuple(tuple(body.local_to_world(v)) for v in shape.get_vertices())))
            else:
                centre = tuple(body.local_to_world(shape.offset))
                shapes.append(Shape(centre=centre, radius=shape.radius, angle=body.angle))
    pivots = [c for c in world.space.constraints if isinstance(c, pymunk.PivotJoint)]
    return shapes, [tuple(pivot.a.local_to_world(pivot.anchor_a)) for pivot in pivots]


def draw(world, terrain: Terrain, size: tuple[int, int]) -> np.ndarray:
    """The world's current state as an ``H x W x 3`` uint8 frame of ``size`` (width, height)."""
    shapes, joints = pymunk_shapes(world) if hasattr(world, "space") else box2d_shapes(world)
    x = float(world.bodies[0].position[0])
    xs, heights = zip(*terrain.points)
    ground = float(np.interp(x, xs, heights))
    canvas = Canvas(size, (x, ground - BELOW_GROUND + SPAN * size[1] / size[0] / 2), SPAN, SKY)
    canvas.marks(1.0, MARKS)
    _terrain(canvas, terrain)
    for index, shape in enumerate(shapes):
        if shape.vertices:
            canvas.polygon(shape.vertices, ROOT if index == 0 else RECTANGLE, OUTLINE)
        else:
            canvas.circle(shape.centre, shape.radius, CIRCLE, OUTLINE)
            x, y = shape.centre
            rim = (x + shape.radius * math.cos(shape.angle), y + shape.radius * math.sin(shape.angle))
            canvas.line([shape.centre, rim], OUTLINE)
    for anchor in joints:
        canvas.circle(anchor, JOINT_RADIUS, JOINT)
    return canvas.frame()


def _terrain(canvas: Canvas, terrain: Terrain) -> None:
    """The ground polyline in view, filled down to below the frame (and flat beyond its ends)."""
    points = terrain.points
    low, high = canvas.x_range
    bottom = canvas.y_range[0] - 1.0
    inside = [p for p in points if low - 1.0 <= p[0] <= high + 1.0]
    edge = [(min(low, points[0][0]) - 1.0, points[0][1])] if low < points[0][0] else []
    edge += inside
    if high > points[-1][0]:
        edge.append((high + 1.0, points[-1][1]))
    if len(edge) < 2:
        return
    canvas.polygon([*edge, (edge[-1][0], bottom), (edge[0][0], bottom)], GROUND)
    canvas.line(edge, GROUND_EDGE, width=2.0)
    for polygon in terrain.obstacles:  # a hardcore terrain's stumps, pit walls and stairs
        if max(x for x, _ in polygon) >= low - 1.0 and min(x for x, _ in polygon) <= high + 1.0:
            canvas.polygon(list(polygon), GROUND)
            canvas.line([*polygon, polygon[0]], GROUND_EDGE, width=2.0)
