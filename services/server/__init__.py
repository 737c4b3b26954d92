"""The HTTP service: the coordinator that owns every experiment under a data folder, its REST routes, events and dashboard."""
