"""The coordinator, in rooms: ``server`` (HTTP) -> ``experiment`` (spec, engine, dispatch) -> ``storage``;
``client`` (a running service from Python or a terminal); ``analysis`` (the log's statistics and report,
nothing of the service); ``cli`` the ``coopt`` command over them all."""
