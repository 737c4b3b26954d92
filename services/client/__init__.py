"""Talking to a running ``coopt serve`` from Python or a terminal, and the progress bar both front ends show."""
