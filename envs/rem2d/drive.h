/* What Python sees of drive.c (it is also cffi's cdef, so: declarations only, no preprocessor). */

/* One built robot: Chipmunk's functions (addresses from pymunk's compiled module), its space,
   bodies in World order (root first), joint j's motor, parent body index and rest angle
   (its child is body j + 1), the step's dt and the interval of root x that lets an episode go on. */
typedef struct {
    void *space_step, *body_get_angle, *simple_motor_set_rate, *body_get_position;
    void *space;
    void **bodies;
    int n_bodies;
    void **motors;
    int *parents;
    double *rests;
    int n_joints;
    double dt, x_low, x_high;
} Rem2DRobot;

/* Up to n_rows steps with targets[k * n_joints + j] for joint j at step k; xs[k] gets the root's x
   after step k. Returns the steps taken: n_rows, or fewer if a step left the root's x outside
   [x_low, x_high] (that step is the last). */
int rem2d_drive(const Rem2DRobot *robot, const double *targets, int n_rows, double gain, double *xs);

/* SHA-256 of drive.h and drive.c as they were compiled (native.py checks it against the sources). */
const char *rem2d_drive_digest(void);
