"""Budget strategies and design searches: pure, deterministic logic (no Ray, no service)."""
