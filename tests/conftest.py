"""Shared test set-up: figures render headless."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
