"""The REST routes, one router per tag: ``service`` (health, workers, the dashboard), ``experiments``, ``results``."""
