"""Baseline controllers as drop-in ``velocity`` / ``altitude`` blocks (issue 6)."""
