"""A placed robot as a MuJoCo model, built at run time with MjSpec, and the model-predictive view of it.

World: y up, gravity -9.81, dt 1/240, and the task's terrain (``tasks.py``;
the study's FlatTerrainTask is a box floor of half extents 40 x 1 x 10
centred at y = -1, its top at y = 0): static boxes in the world body, and a
heightfield as a MuJoCo hfield turned so that its elevation is +y, with
Bullet's vertices (its heights set after compiling, since MuJoCo rescales
the data it is given to [0, 1]; stored as float32, Bullet's as doubles) and
the same split of each grid cell into two triangles.

Links are bodies with explicit mass and Bullet's capsule inertia, frames at
their centres; hinges sit at the child's start; fixed joints weld. Contacts
follow the Bullet world: robot links collide with the floor and with each
other except rigidly attached links (MuJoCo never collides bodies welded
together) and a hinged child with its direct parent (explicit excludes;
MuJoCo's own parent filter is off because it would also exclude the parent's
welded neighbours, which Bullet lets collide). Friction is combined as Bullet
does for the terrain, link x prop, e.g. 0.9 x 0.5 = 0.45 (the terrain has
priority; every link of the shipped grammar has friction 0.9); between links
MuJoCo takes the larger, 0.9 (Bullet: 0.81).

Joint motors, calibrated against Bullet's ``btMultiBodyJointMotor``, which
RoboGrammar drives with position target q*, kp 0.01, velocity target 0,
kd 0.5 and an impulse limit of torque x dt (torque 1.0). That motor is a
velocity constraint, solved together with gravity and contacts: each step it
applies whatever torque (up to the limit) makes the joint velocity

    v' = (1 - kd) v + (kp / dt) (q* - q)                         (Bullet)

so a joint holds its target against loads below 1 N m, and it tracks the
target as a velocity servo, v -> kp / (kd dt) (q* - q) = 4.8/s x error (a
0.21 s time constant at dt = 1/240), reached within a few steps.

MuJoCo has no force-limited constraint with a moving target, so each hinge
gets a position actuator, i.e. a stiff velocity servo with that same rate:

    force = kv (4.8 (q* - q) - v),  kv = S m / dt,  |force| <= 1 N m

where m = 1 / (M^-1)_jj is the joint's effective inertia at the rest pose
(the inertia Bullet's constraint row sees) and S = 50 its stiffness.
``implicitfast`` integration treats the damping implicitly (stable for any
S; MuJoCo drops it while the force is clamped), so one step cuts a velocity
error to 1/(1 + S) (Bullet: 1/2) and a load L costs a steady error of
L dt / (4.8 S m) instead of Bullet's zero: about 0.008 rad for a leg holding
up a small body. S = 1 would match Bullet's one-step update exactly for an
unloaded joint but let legs sag by 0.2 rad under their body's weight.
``tests/test_robogrammar_sim.py`` checks the tracking rate against Bullet's
recursion, the holding stiffness and the torque limit.

Warm starts are disabled so that a step depends only on the physics state:
then a rollout gives the same result whichever thread's MjData runs it, and
rolling a plan out in pieces (MPPI's executed trajectory) or in one go (a
replay) gives the same trajectory bit for bit. Auto-reset is disabled so a
diverging simulation shows up as NaN instead of silently restarting.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from coopt.envs.robogrammar.geometry import quat_conj, quat_matrix, quat_mul
from coopt.envs.robogrammar.robot import Robot
from coopt.envs.robogrammar.tasks import DEFAULT_TASK, Heightfield, Objective, Task, task

TIMESTEP = 1.0 / 240.0
GRAVITY = (0.0, -9.81, 0.0)
HFIELD_TO_Y_UP = (np.sqrt(0.5), -np.sqrt(0.5), 0.0, 0.0)  # -90 degrees about x: local z -> +y, local y -> -z
HFIELD_BASE = 0.5  # depth of the hfield's solid below its lowest point (Bullet's has none; nothing goes there)
# RoboGrammar's joint defaults (graph.h), in Bullet's units
MOTOR_KP = 0.01
MOTOR_KD = 0.5
MOTOR_TORQUE = 1.0
SERVO_STIFFNESS = 50.0  # S above: kv = S m / dt
STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


def mujoco_gains(effective_inertia: np.ndarray, timestep: float = TIMESTEP) -> tuple[np.ndarray, np.ndarray]:
    """Position gain and damping of MuJoCo actuators standing in for RoboGrammar's Bullet joint motor."""
    kv = SERVO_STIFFNESS * effective_inertia / timestep
    kp = kv * MOTOR_KP / (MOTOR_KD * timestep)
    return kp, kv


def build_model(robot: Robot, terrain: Task | None = None) -> mujoco.MjModel:
    """``robot`` at rest on ``terrain`` (default the study's flat floor) as a compiled MuJoCo model."""
    terrain = task(DEFAULT_TASK) if terrain is None else terrain
    spec = mujoco.MjSpec()
    spec.option.timestep = TIMESTEP
    spec.option.gravity = GRAVITY
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.disableflags |= (
        mujoco.mjtDisableBit.mjDSBL_FILTERPARENT
        | mujoco.mjtDisableBit.mjDSBL_WARMSTART
        | mujoco.mjtDisableBit.mjDSBL_AUTORESET
    )
    link_friction = robot.links[0].friction
    for i, box in enumerate(terrain.boxes):
        spec.worldbody.add_geom(
            name="floor" if i == 0 else f"prop{i}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=box.half_extents,
            pos=box.centre,
            friction=(link_friction * box.friction, 0.005, 0.0001),
            priority=1,
        )
    if terrain.heightfield is not None:
        _add_heightfield(spec, terrain.heightfield, link_friction)
    bodies = []
    for i, link in enumerate(robot.links):
        parent = spec.worldbody if link.parent < 0 else bodies[link.parent]
        if link.parent < 0:
            pos, quat = robot.positions[i], robot.rotations[i]
        else:
            pos, quat = _relative_pose(robot, link.parent, i)
        body = parent.add_body(
            name=link.name,
            pos=pos,
            quat=quat,
            mass=link.mass,
            inertia=link.inertia,
            ipos=(0.0, 0.0, 0.0),
            explicitinertial=True,
        )
        half = link.length / 2
        body.add_geom(
            name=link.name,
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=(-half, 0.0, 0.0, half, 0.0, 0.0),
            size=(link.radius, 0.0, 0.0),
            friction=(link.friction, 0.005, 0.0001),
        )
        if link.joint_type == "free":
            body.add_freejoint(name=link.name)
        elif link.joint_type == "hinge":
            body.add_joint(name=link.name, type=mujoco.mjtJoint.mjJNT_HINGE, axis=link.joint_axis, pos=(-half, 0, 0))
            spec.add_exclude(bodyname1=robot.links[link.parent].name, bodyname2=link.name)
            spec.add_actuator(
                name=link.name,
                target=link.name,
                trntype=mujoco.mjtTrn.mjTRN_JOINT,
                gaintype=mujoco.mjtGain.mjGAIN_FIXED,
                biastype=mujoco.mjtBias.mjBIAS_AFFINE,
                forcelimited=True,
                forcerange=(-MOTOR_TORQUE, MOTOR_TORQUE),
            )
        bodies.append(body)
    model = spec.compile()
    if terrain.heightfield is not None:
        model.hfield_data[:] = _hfield_data(terrain.heightfield).ravel()
    kp, kv = mujoco_gains(_effective_inertia(model))
    model.actuator_gainprm[:, 0] = kp
    model.actuator_biasprm[:, 1] = -kp
    model.actuator_biasprm[:, 2] = -kv
    return model


def _add_heightfield(spec: mujoco.MjSpec, field: Heightfield, link_friction: float) -> None:
    """The heightfield as an hfield geom: its grid over x and z, its elevation 2 x half_extents_y up from the bottom."""
    half_x, half_y, half_z = field.half_extents
    rows, columns = field.heights.shape
    spec.add_hfield(
        name="terrain",
        size=(half_x, half_z, 2.0 * half_y, HFIELD_BASE),
        nrow=columns,
        ncol=rows,
        userdata=_hfield_data(field).ravel().tolist(),
    )
    x, y, z = field.centre
    spec.worldbody.add_geom(
        name="terrain",
        type=mujoco.mjtGeom.mjGEOM_HFIELD,
        hfieldname="terrain",
        pos=(x, y - half_y, z),
        quat=HFIELD_TO_Y_UP,
        friction=(link_friction * field.friction, 0.005, 0.0001),
        priority=1,
    )


def _hfield_data(field: Heightfield) -> np.ndarray:
    """Bullet's heights (x along rows, z along columns) in MuJoCo's layout: row r at local y, i.e. world z, reversed.

    MuJoCo's grid rows run along the hfield's local y, which the turn to y up
    makes world -z; its columns along x. Each cell is split along the same
    diagonal as Bullet's (sim.cpp's btHeightfieldTerrainShape without flipped
    quad edges: from (x + 1, z) to (x, z + 1)).
    """
    return field.heights[:, ::-1].T


def _relative_pose(robot: Robot, parent: int, child: int):
    """Child centre and orientation in the parent's frame, from the placed rest pose."""
    rotation = quat_conj(robot.rotations[parent])
    offset = quat_matrix(robot.rotations[parent]).T @ (robot.positions[child] - robot.positions[parent])
    return offset, quat_mul(rotation, robot.rotations[child])


def _effective_inertia(model: mujoco.MjModel) -> np.ndarray:
    """1 / (M^-1)_jj at the rest pose for each actuated hinge: the inertia Bullet's motor sees."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    inverse = np.zeros((model.nv, model.nv))
    mujoco.mj_solveM(model, data, inverse, np.eye(model.nv))
    dofs = model.jnt_dofadr[model.actuator_trnid[:, 0]]
    return 1.0 / inverse[dofs, dofs]


@dataclass(frozen=True)
class RolloutModel:
    """What a model-predictive controller needs of one design: a model to roll out and how to score it.

    ``initial_state`` is the full physics state (``mjSTATE_FULLPHYSICS``) of
    the robot at rest on the floor; controls are joint target angles, one per
    actuated hinge (``model.nu``). A control step holds one target for
    ``substeps`` physics steps. ``objective`` and ``horizon`` are the task's:
    its reward's weights and the control steps it has MPPI plan ahead.
    """

    model: mujoco.MjModel
    initial_state: np.ndarray
    substeps: int
    result_bound: float
    failure_fitness: float
    keep_above_bound: bool = False
    objective: Objective = Objective()
    horizon: int = 16

    def rewards(self, states: np.ndarray) -> np.ndarray:
        """RoboGrammar's per-step objective for states of shape (..., nstate) after each physics step.

        direction x (x component of the base's x axis) + up x (y component of
        its up axis) + velocity x (forward velocity of the base's centre); the
        study's task weights them -2, 2, 2. The robot starts turned 180 degrees
        about y, so standing still scores 4 there.
        """
        nq = self.model.nq
        _, x, y, z = (states[..., 4 + k] for k in range(4))  # the base quaternion, after time and position
        x_axis_x = 1.0 - 2.0 * (y * y + z * z)
        up_y = 1.0 - 2.0 * (x * x + z * z)
        forward = states[..., 1 + nq]  # the free joint's world-frame linear velocity, x
        weights = self.objective
        return weights.direction * x_axis_x + weights.up * up_y + weights.velocity * forward

    def score(self, rewards: np.ndarray) -> tuple[float, str | None]:
        """Fitness of a trajectory and why it is flagged, if it is.

        The fitness is the mean reward per physics step. A non-finite mean
        scores ``failure_fitness``; so does a mean above ``result_bound``,
        unless ``keep_above_bound``, when it keeps its value (flagged either way).
        """
        fitness = float(np.mean(rewards))
        if not np.isfinite(fitness):
            return self.failure_fitness, "simulation diverged (non-finite state)"
        if fitness > self.result_bound:
            reason = f"result {fitness:.3g} above {self.result_bound:g}: simulation instability"
            return (fitness, reason + " (kept)") if self.keep_above_bound else (self.failure_fitness, reason)
        return fitness, None


def initial_state(model: mujoco.MjModel) -> np.ndarray:
    data = mujoco.MjData(model)
    state = np.empty(mujoco.mj_stateSize(model, STATE))
    mujoco.mj_getState(model, data, state, STATE)
    return state
