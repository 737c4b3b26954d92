"""Hand-derived reference designs of the shipped grammar, as rule sequences.

Each leg is finished before the next segment gets its legs, so every
"first match" lands on the leg just made: shoulder joint, then a second limb
link and its knee joint. They serve as known answers for the tests, as the
benchmark robot, and as starting points for anyone exploring the grammar.
"""

from __future__ import annotations


def _legged_segment(shoulder: str, knee: str) -> list[str]:
    """Legs (a mirrored pair) for the next plain body segment: mount, two links, two joints."""
    return [
        "make_body_with_legs",
        shoulder,
        "append_limb_link",
        knee,
        "end_limb",
        "make_normal_limb_link",
        "make_normal_limb_link",
    ]


# 5 body segments joined by 4 swing hinges: 5 links, 4 degrees of freedom.
SNAKE = (
    ["make_robot"]
    + ["append_body"] * 4
    + ["make_body_without_legs"] * 5
    + ["end_head", "end_tail"]
    + ["make_swing_body_joint"] * 4
)

# 3 rigidly joined segments, each with a pair of two-link legs (swing shoulder,
# obtuse-lift knee): 3 + 6 mounts + 12 limb links = 21 links, 12 degrees of freedom.
INSECT = (
    ["make_robot", "append_body", "append_body"]
    + _legged_segment("make_swing_limb_joint", "make_obtuse_lift_limb_joint") * 3
    + ["end_head", "end_tail", "make_fixed_body_joint", "make_fixed_body_joint"]
)

# 2 segments on a roll hinge, each with a pair of two-link legs:
# 2 + 4 + 8 = 14 links, 1 + 8 = 9 degrees of freedom.
QUADRUPED = (
    ["make_robot", "append_body"]
    + _legged_segment("make_swing_limb_joint", "make_obtuse_lift_limb_joint") * 2
    + ["end_head", "end_tail", "make_roll_body_joint"]
)

# The smallest walker: 2 rigidly joined segments with one-link legs
# (obtuse lift): 2 + 4 + 4 = 10 links, 4 degrees of freedom.
SHORT_LEGS = (
    ["make_robot", "append_body"]
    + ["make_body_with_legs"] * 2
    + ["end_limb"] * 2
    + ["make_normal_limb_link"] * 2
    + ["end_head", "end_tail", "make_fixed_body_joint"]
    + ["make_obtuse_lift_limb_joint"] * 2
)
