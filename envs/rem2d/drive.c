/* The stepping loop of a rem2d episode on pymunk's Chipmunk (envs/rem2d/world.py, World.drive).

   It calls Chipmunk through the function pointers of pymunk's own compiled
   module, so nothing links against pymunk's library and the space is the one
   pymunk built. Every value is computed with the same double operations, in
   the same order, as the Python loop it replaces:
   rate = gain * (angle[child] - angle[parent] - rest - target), all angles
   read before any rate is set, one cpSpaceStep, then the root's x.
   Build flags keep the compiler from fusing or reordering them (no FMA
   contraction, no fast-math). */

#include "drive.h"

typedef struct cpSpace cpSpace;
typedef struct cpBody cpBody;
typedef struct cpConstraint cpConstraint;
typedef struct cpVect { double x, y; } cpVect;  /* Chipmunk's, with cpFloat = double as pymunk builds it */

const char *rem2d_drive_digest(void)
{
    return REM2D_DRIVE_DIGEST;
}

int rem2d_drive(const Rem2DRobot *robot, const double *targets, int n_rows, double gain, double *xs)
{
    void (*space_step)(cpSpace *, double) = (void (*)(cpSpace *, double))robot->space_step;
    double (*get_angle)(cpBody *) = (double (*)(cpBody *))robot->body_get_angle;
    void (*set_rate)(cpConstraint *, double) = (void (*)(cpConstraint *, double))robot->simple_motor_set_rate;
    cpVect (*get_position)(cpBody *) = (cpVect(*)(cpBody *))robot->body_get_position;
    cpBody **bodies = (cpBody **)robot->bodies;
    cpConstraint **motors = (cpConstraint **)robot->motors;
    double angles[robot->n_bodies];

    for (int k = 0; k < n_rows; k++) {
        const double *row = targets + (long)k * robot->n_joints;
        for (int b = 0; b < robot->n_bodies; b++)
            angles[b] = get_angle(bodies[b]);
        for (int j = 0; j < robot->n_joints; j++)
            set_rate(motors[j], gain * (angles[j + 1] - angles[robot->parents[j]] - robot->rests[j] - row[j]));
        space_step((cpSpace *)robot->space, robot->dt);
        double x = get_position(bodies[0]).x;
        xs[k] = x;
        if (x < robot->x_low || x > robot->x_high)
            return k + 1;
    }
    return n_rows;
}
