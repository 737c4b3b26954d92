"""Errors the command line reports in one line (kept free of Ray imports, so `coopt report` stays fast)."""


class RayClusterError(RuntimeError):
    """The Ray cluster at ``--ray-address`` cannot be joined; the message says why, in one line."""


class RayClusterLost(RayClusterError):
    """The Ray cluster at ``--ray-address`` went away mid-run; the stored results resume with the same command."""
