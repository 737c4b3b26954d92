"""A frame of an Evogym task: its voxels drawn from the simulator's point masses, in evogym's colours.

evogym's own viewer (``render_mode="rgb_array"`` upstream) draws with
OpenGL through a GLFW window, so it needs a display (evogym's CI runs it
under Xvfb) and a GL driver. Its picture is simple, though - every voxel a
quad through its four corner points, coloured by type - so it is drawn here
with Pillow from the same state, headless and at a fraction of the cost,
with the colours of evogym's ``Interface::render_boxels``: rigid voxels
dark grey, soft light grey, horizontal actuators orange and vertical ones
blue, each shaded by its strain (the mean length of the two sides it
stretches over their rest length) through evogym's own colour tables
(``Colors.h``, :data:`ORANGE`, :data:`BLUE`), the robot's outline in
evogym's dark blue, fixed voxels dark grey, the background and its voxel
grid as evogym's. A task's other objects are drawn the same way: terrain
made only of fixed voxels from its grid cells (it never moves), any other
object (a package, a beam, a soft bridge, loose blocks) through its own
point masses, outlined, under the robot. The camera follows the robot's
centre of mass across, 3.2 m (32 voxels) wide, with the top of the fixed
voxels under the robot near the frame's bottom, and moves up when the robot
climbs out of the frame's top.

Which point masses are a voxel's corners is not in evogym's Python API:
:func:`layout` follows ``ObjectCreator::read_object_from_array``,
which numbers the points as it walks the voxels row by row from the top,
sharing a corner with a connected neighbour already walked, for any
object (``tests/test_render.py`` checks the corners against the points'
rest positions, of robots and of a package).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from coopt.envs.render import Canvas

VOXEL = 0.1  # metres, evogym's voxel size
SPAN = 3.2  # metres across the frame
BELOW_GROUND = 0.4  # metres from the frame's bottom up to the ground's top
BACKGROUND = (244, 245, 247)
GRID = (204, 204, 204)
EDGE = (0, 63, 92)
FIXED = RIGID = (38, 38, 38)
SOFT = (191, 191, 191)
RIGID_TYPE, SOFT_TYPE, HORIZONTAL, VERTICAL, FIXED_TYPE = 1, 2, 3, 4, 5
# Colors.h's tables at the indices setColorInterval uses: 0..50 for a stretched actuator, 50..100 compressed.
ORANGE = (
    (1.0, 0.96078, 0.92156), (0.99968, 0.95603, 0.91237), (0.99936, 0.95127, 0.90318), (0.99904, 0.94652, 0.89399),
    (0.99873, 0.94177, 0.8848), (0.99841, 0.93701, 0.87561), (0.99809, 0.93226, 0.86642), (0.99778, 0.92751, 0.85723),
    (0.99746, 0.92275, 0.84804), (0.99714, 0.918, 0.83885), (0.99683, 0.91325, 0.82966), (0.99651, 0.90849, 0.82047),
    (0.99619, 0.90374, 0.81128), (0.99588, 0.8976, 0.79912), (0.99556, 0.89063, 0.78518), (0.99524, 0.88366, 0.77124),
    (0.99492, 0.87668, 0.75729), (0.99461, 0.86971, 0.74335), (0.99429, 0.86274, 0.72941), (0.99397, 0.85577, 0.71546),
    (0.99366, 0.8488, 0.70152), (0.99334, 0.84183, 0.68758), (0.99302, 0.83485, 0.67363), (0.99271, 0.82788, 0.65969),
    (0.99239, 0.82091, 0.64575), (0.99215, 0.81299, 0.63093), (0.99215, 0.80221, 0.6135), (0.99215, 0.79144, 0.59607),
    (0.99215, 0.78066, 0.57864), (0.99215, 0.76989, 0.56122), (0.99215, 0.75912, 0.54379), (0.99215, 0.74834, 0.52636),
    (0.99215, 0.73757, 0.50893), (0.99215, 0.72679, 0.4915), (0.99215, 0.71602, 0.47407), (0.99215, 0.70524, 0.45664),
    (0.99215, 0.69447, 0.43921), (0.99215, 0.68369, 0.42178), (0.99215, 0.6732, 0.40657), (0.99215, 0.66274, 0.39168),
    (0.99215, 0.65228, 0.37678), (0.99215, 0.64183, 0.36189), (0.99215, 0.63137, 0.34699), (0.99215, 0.62091, 0.3321),
    (0.99215, 0.61045, 0.31721), (0.99215, 0.6, 0.30231), (0.99215, 0.58954, 0.28742), (0.99215, 0.57908, 0.27252),
    (0.99215, 0.56862, 0.25763), (0.99215, 0.55816, 0.24274), (0.99025, 0.54723, 0.22879), (0.98645, 0.53582, 0.2158),
    (0.98265, 0.52442, 0.20281), (0.97884, 0.51301, 0.18981), (0.97504, 0.5016, 0.17682), (0.97124, 0.49019, 0.16383),
    (0.96743, 0.47878, 0.15084), (0.96363, 0.46737, 0.13784), (0.95983, 0.45597, 0.12485), (0.95603, 0.44456, 0.11186),
    (0.95222, 0.43315, 0.09887), (0.94842, 0.42174, 0.08587), (0.94414, 0.41045, 0.07379), (0.93654, 0.39999, 0.06809),
    (0.92893, 0.38954, 0.06238), (0.92133, 0.37908, 0.05668), (0.91372, 0.36862, 0.05098), (0.90612, 0.35816, 0.04527),
    (0.89851, 0.34771, 0.03957), (0.8909, 0.33725, 0.03386), (0.8833, 0.32679, 0.02816), (0.87569, 0.31633, 0.02245),
    (0.86809, 0.30588, 0.01675), (0.86048, 0.29542, 0.01105), (0.85288, 0.28496, 0.00534), (0.83885, 0.27807, 0.00439),
    (0.82269, 0.27237, 0.00503), (0.80653, 0.26666, 0.00566), (0.79037, 0.26096, 0.00629), (0.77421, 0.25525, 0.00693),
    (0.75805, 0.24955, 0.00756), (0.74188, 0.24385, 0.00819), (0.72572, 0.23814, 0.00883), (0.70956, 0.23244, 0.00946),
    (0.6934, 0.22673, 0.0101), (0.67724, 0.22103, 0.01073), (0.66108, 0.21532, 0.01136), (0.64634, 0.20998, 0.01188),
    (0.63398, 0.20522, 0.0122), (0.62162, 0.20047, 0.01251), (0.60926, 0.19572, 0.01283), (0.59691, 0.19096, 0.01315),
    (0.58455, 0.18621, 0.01346), (0.57219, 0.18146, 0.01378), (0.55983, 0.1767, 0.0141), (0.54747, 0.17195, 0.01441),
    (0.53511, 0.1672, 0.01473), (0.52275, 0.16244, 0.01505), (0.51039, 0.15769, 0.01536), (0.49803, 0.15294, 0.01568),
)  # fmt: skip
BLUE = (
    (0.96862, 0.98431, 1.0), (0.9607, 0.97924, 0.99746), (0.95278, 0.97417, 0.99492), (0.94486, 0.9691, 0.99239),
    (0.93693, 0.96403, 0.98985), (0.92901, 0.95896, 0.98732), (0.92109, 0.95389, 0.98478), (0.91317, 0.94882, 0.98225),
    (0.90524, 0.94375, 0.97971), (0.89732, 0.93868, 0.97718), (0.8894, 0.93361, 0.97464), (0.88148, 0.92854, 0.97211),
    (0.87355, 0.92346, 0.96957), (0.86583, 0.91839, 0.96704), (0.85822, 0.91332, 0.9645), (0.85062, 0.90825, 0.96197),
    (0.84301, 0.90318, 0.95943), (0.83541, 0.89811, 0.9569), (0.8278, 0.89304, 0.95436), (0.8202, 0.88797, 0.95183),
    (0.81259, 0.8829, 0.94929), (0.80499, 0.87783, 0.94676), (0.79738, 0.87276, 0.94422), (0.78978, 0.86769, 0.94169),
    (0.78217, 0.86262, 0.93915), (0.7733, 0.85747, 0.93614), (0.76062, 0.85208, 0.9317), (0.74795, 0.8467, 0.92727),
    (0.73527, 0.84131, 0.92283), (0.72259, 0.83592, 0.91839), (0.70992, 0.83054, 0.91396), (0.69724, 0.82515, 0.90952),
    (0.68457, 0.81976, 0.90509), (0.67189, 0.81437, 0.90065), (0.65921, 0.80899, 0.89621), (0.64654, 0.8036, 0.89178),
    (0.63386, 0.79821, 0.88734), (0.62119, 0.79283, 0.8829), (0.60546, 0.78439, 0.8793), (0.5893, 0.77551, 0.87581),
    (0.57314, 0.76664, 0.87233), (0.55698, 0.75777, 0.86884), (0.54081, 0.7489, 0.86535), (0.52465, 0.74002, 0.86187),
    (0.50849, 0.73115, 0.85838), (0.49233, 0.72228, 0.8549), (0.47617, 0.7134, 0.85141), (0.46001, 0.70453, 0.84793),
    (0.44385, 0.69566, 0.84444), (0.42768, 0.68678, 0.84095), (0.41311, 0.67791, 0.83668), (0.40011, 0.66904, 0.83161),
    (0.38712, 0.66017, 0.82653), (0.37413, 0.65129, 0.82146), (0.36114, 0.64242, 0.81639), (0.34814, 0.63355, 0.81132),
    (0.33515, 0.62467, 0.80625), (0.32216, 0.6158, 0.80118), (0.30917, 0.60693, 0.79611), (0.29617, 0.59805, 0.79104),
    (0.28318, 0.58918, 0.78597), (0.27019, 0.58031, 0.7809), (0.25751, 0.57124, 0.77579), (0.24705, 0.56078, 0.7704),
    (0.2366, 0.55032, 0.76502), (0.22614, 0.53986, 0.75963), (0.21568, 0.52941, 0.75424), (0.20522, 0.51895, 0.74886),
    (0.19477, 0.50849, 0.74347), (0.18431, 0.49803, 0.73808), (0.17385, 0.48758, 0.73269), (0.16339, 0.47712, 0.72731),
    (0.15294, 0.46666, 0.72192), (0.14248, 0.4562, 0.71653), (0.13202, 0.44575, 0.71115), (0.12346, 0.43553, 0.70386),
    (0.11554, 0.42539, 0.69593), (0.10762, 0.41525, 0.68801), (0.0997, 0.4051, 0.68009), (0.09178, 0.39496, 0.67217),
    (0.08385, 0.38482, 0.66425), (0.07593, 0.37468, 0.65632), (0.06801, 0.36454, 0.6484), (0.06009, 0.3544, 0.64048),
    (0.05216, 0.34426, 0.63256), (0.04424, 0.33412, 0.62463), (0.03632, 0.32398, 0.61671), (0.03137, 0.31372, 0.60594),
    (0.03137, 0.30326, 0.59041), (0.03137, 0.29281, 0.57488), (0.03137, 0.28235, 0.55935), (0.03137, 0.27189, 0.54383),
    (0.03137, 0.26143, 0.5283), (0.03137, 0.25098, 0.51277), (0.03137, 0.24052, 0.49724), (0.03137, 0.23006, 0.48171),
    (0.03137, 0.2196, 0.46619), (0.03137, 0.20915, 0.45066), (0.03137, 0.19869, 0.43513), (0.03137, 0.18823, 0.4196),
)  # fmt: skip
TOP, BOTTOM, LEFT, RIGHT = range(4)


Layout = dict[tuple[int, int], tuple[tuple[int, int, int, int], tuple[bool, bool, bool, bool]]]


@lru_cache(maxsize=256)
def _layout(rows: tuple[tuple[int, ...], ...], pairs: tuple[tuple[int, int], ...]) -> Layout:
    height, width = len(rows), len(rows[0])
    linked = {(y, x): [False] * 4 for y in range(height) for x in range(width)}
    for a, b in pairs:
        a, b = min(a, b), max(a, b)
        if b - a == 1 and width != 1:
            linked[divmod(a, width)][RIGHT] = linked[divmod(b, width)][LEFT] = True
        if b - a == width:
            linked[divmod(a, width)][BOTTOM] = linked[divmod(b, width)][TOP] = True
    corners: dict[tuple[int, int], list[int]] = {}  # (y, x) -> top left, top right, bottom right, bottom left
    count = 0
    for y in range(height):
        for x in range(width):
            if rows[y][x] == 0:
                continue
            here = linked[(y, x)]
            near = {
                side: corners.get(cell) if here[side] else None
                for side, cell in ((TOP, (y - 1, x)), (BOTTOM, (y + 1, x)), (LEFT, (y, x - 1)), (RIGHT, (y, x + 1)))
            }

            diagonal = {}  # the diagonal neighbour a voxel shares a corner with, through a side neighbour
            for vertical, horizontal, dy, dx in (
                (TOP, LEFT, -1, -1),
                (TOP, RIGHT, -1, 1),
                (BOTTOM, LEFT, 1, -1),
                (BOTTOM, RIGHT, 1, 1),
            ):
                across = (here[vertical] and linked[(y + dy, x)][horizontal]) or (
                    here[horizontal] and linked[(y, x + dx)][vertical]
                )
                diagonal[(vertical, horizontal)] = corners.get((y + dy, x + dx)) if across else None
            # Each corner as ObjectCreator takes it, in its order (top left, top right, bottom left, bottom
            # right): the last of the three walked neighbours sharing it, else a new point.
            own: dict[str, int] = {}
            for name, shared in (
                ("top left", ((near[TOP], 3), (near[LEFT], 1), (diagonal[(TOP, LEFT)], 2))),
                ("top right", ((near[TOP], 2), (near[RIGHT], 0), (diagonal[(TOP, RIGHT)], 3))),
                ("bottom left", ((near[BOTTOM], 0), (near[LEFT], 2), (diagonal[(BOTTOM, LEFT)], 1))),
                ("bottom right", ((near[BOTTOM], 1), (near[RIGHT], 3), (diagonal[(BOTTOM, RIGHT)], 0))),
            ):
                point = None
                for neighbour, corner in shared:
                    if neighbour is not None:
                        point = neighbour[corner]
                if point is None:
                    point, count = count, count + 1
                own[name] = point
            corners[(y, x)] = [own["top left"], own["top right"], own["bottom right"], own["bottom left"]]
    return {
        cell: (tuple(points), tuple(not linked[cell][side] for side in (TOP, RIGHT, BOTTOM, LEFT)))  # type: ignore[misc]
        for cell, points in corners.items()
    }


def layout(body: np.ndarray, connections: np.ndarray) -> Layout:
    """For each voxel ``(row, column)`` of ``body`` (row 0 at the top): the indices among the robot's
    points of its top left, top right, bottom right and bottom left corners, as evogym numbers them
    for the voxel connections ``connections`` (``(2, k)``, indices into the flattened body), and
    whether its top, right, bottom and left sides are on the surface (no connected neighbour there)."""
    rows = tuple(tuple(int(v) for v in row) for row in np.asarray(body))
    pairs = tuple((int(a), int(b)) for a, b in np.asarray(connections, dtype=int).T)
    return _layout(rows, pairs)


@dataclass(frozen=True)
class Scene:
    """A task's world but the robot: its fixed terrain's cells and its other objects.

    ``fixed``: the world grid cells (x, y, y up) of objects made only of fixed voxels;
    ``objects``: every other object's name, body (row 0 at the top) and connections."""

    fixed: tuple[tuple[int, int], ...]
    objects: tuple[tuple[str, np.ndarray, np.ndarray], ...]

    @classmethod
    def of(cls, world) -> Scene:
        """The scene of an ``evogym.EvoWorld`` whose robot is the object named ``robot``."""
        fixed, objects = [], []
        for name, obj in world.objects.items():
            if name == "robot":
                continue
            if np.all(obj.grid[obj.grid != 0] == FIXED_TYPE):
                fixed.extend((obj.pos.x + x, obj.pos.y + y) for y, x in zip(*np.nonzero(obj.grid)))
            else:
                objects.append((name, obj.get_structure(), obj.get_connections()))
        return cls(tuple(fixed), tuple(objects))

    def floor(self, points: np.ndarray) -> float:
        """The top (m) of the highest fixed voxel under ``points`` (the robot's) and not above their
        lowest by more than half a voxel: what the robot stands on; their lowest when none is."""
        left, right, lowest = points[0].min(), points[0].max(), points[1].min()
        tops = [
            (y + 1) * VOXEL
            for x, y in self.fixed
            if left - VOXEL <= x * VOXEL <= right and (y + 1) * VOXEL <= lowest + VOXEL / 2
        ]
        return max(tops, default=float(lowest))


def draw(sim, body: np.ndarray, connections: np.ndarray, scene: Scene, size: tuple[int, int]):
    """The simulation's current state as an ``H x W x 3`` uint8 frame of ``size``.

    ``sim`` is the EvoGymBase env (its ``object_pos_at_time``), ``body`` and ``connections`` the robot's."""
    time = sim.get_time()
    points = sim.object_pos_at_time(time, "robot")  # (2, points)
    span_high = SPAN * size[1] / size[0]
    bottom = max(scene.floor(points) - BELOW_GROUND, float(points[1].max()) + VOXEL - span_high)
    canvas = Canvas(size, (float(np.mean(points[0])), bottom + span_high / 2), SPAN, BACKGROUND)
    canvas.marks(VOXEL, GRID, horizontal=True)
    low, high = canvas.x_range
    for x, y in scene.fixed:
        if low - VOXEL <= x * VOXEL <= high:
            cell = [(x * VOXEL, y * VOXEL), ((x + 1) * VOXEL, y * VOXEL)]
            canvas.polygon([*cell, ((x + 1) * VOXEL, (y + 1) * VOXEL), (x * VOXEL, (y + 1) * VOXEL)], FIXED)
    for name, structure, links in scene.objects:
        _voxels(canvas, sim.object_pos_at_time(time, name), structure, links)
    _voxels(canvas, points, body, connections)
    return canvas.frame()


def _voxels(canvas: Canvas, points: np.ndarray, body: np.ndarray, connections: np.ndarray) -> None:
    """An object's voxels through its point masses ``points``, coloured by type, its surface outlined."""
    voxels = layout(body, connections)
    quads = {cell: points[:, list(indices)].T for cell, (indices, _) in voxels.items()}
    for (row, column), quad in quads.items():
        canvas.polygon(quad, _colour(int(body[row][column]), quad))
    for cell, (_, surface) in voxels.items():
        quad = quads[cell]
        for outside, (a, b) in zip(surface, ((0, 1), (1, 2), (2, 3), (3, 0))):
            if outside:
                canvas.line([quad[a], quad[b]], EDGE, width=1.0)


def _colour(kind: int, quad: np.ndarray) -> tuple[int, int, int]:
    """evogym's colour of a voxel of ``kind`` whose corners (top left, top right, bottom right,
    bottom left) stand at ``quad``: an actuator's by the strain of the sides it stretches
    (``setColorInterval``; its last index, 100, would read past the table, so it stops at 99)."""
    if kind in (RIGID_TYPE, FIXED_TYPE):
        return RIGID
    if kind == SOFT_TYPE:
        return SOFT
    sides = ((0, 1), (3, 2)) if kind == HORIZONTAL else ((0, 3), (1, 2))
    strain = float(np.mean([np.linalg.norm(quad[b] - quad[a]) for a, b in sides])) / VOXEL
    if strain >= 1.0:
        index = min(max(int((2.0 - strain) * 50.0), 0), 50)
    else:
        index = min(min(max(int((1.0 - strain) * 50.0), 0), 50) + 50, 99)
    table = ORANGE if kind == HORIZONTAL else BLUE
    return tuple(round(255 * c) for c in table[index])  # type: ignore[return-value]
