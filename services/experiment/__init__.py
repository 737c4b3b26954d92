"""One experiment from spec to rows: validation at the door, the engine that plans and charges tasks, dispatch to the workers."""
