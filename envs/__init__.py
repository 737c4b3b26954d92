"""Co-design problems: a design space, a simulator episode and a complexity measure each.

Nothing here imports Ray, the service or the web framework.
"""
