"""An experiment's state on disk: the SQLite store, its step ledger, the evaluation log's columns, the one-writer lock."""
