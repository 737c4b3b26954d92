"""The coordinator: the only writer of state (registry, step ledger, evaluation log)."""
