"""Errors Ray's driver would print reach coopt's log as one line each, without the raylet's log tail."""

from __future__ import annotations

import logging

import ray._private.worker as ray_worker

from coopt.workers.ray_session import route_cluster_messages

RAYLET_DIED = (
    "Raylet is terminated. Termination is unexpected. Possible reasons include: (1) SIGKILL by the user or "
    "system OOM killer. Last 20 lines of the Raylet logs:\n"
    "    [state-dump] \tNodeManager.ScheduleAndGrantLeases - 1 total (1 active)\n"
    "    [state-dump] DebugString() time ms: 0\n"
)


def test_a_published_error_is_one_log_line_and_the_state_dump_is_dropped(caplog, capsys):
    route_cluster_messages()
    route_cluster_messages()  # idempotent: wrapped once
    with caplog.at_level(logging.WARNING, logger="coopt.workers.ray_session"):
        ray_worker.print_to_stdstream({"lines": [RAYLET_DIED], "pid": "raylet", "is_err": False}, ignore_prefix=False)
    out = capsys.readouterr()
    assert "[state-dump]" not in out.out + out.err + caplog.text
    assert [r.getMessage() for r in caplog.records] == [
        "Ray: Raylet is terminated. Termination is unexpected. Possible reasons include: (1) SIGKILL by the user or "
        "system OOM killer."
    ]


def test_worker_output_still_goes_to_ray(capsys):
    route_cluster_messages()
    ray_worker.print_to_stdstream(
        {
            "lines": ["hello from a worker"],
            "pid": 4242,
            "is_err": False,
            "ip": "1.2.3.4",
            "task_name": "t",
            "actor_name": "",
        },
        ignore_prefix=False,
    )
    assert "hello from a worker" in capsys.readouterr().out
