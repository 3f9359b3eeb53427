"""Processes the package starts (eval's worker pool and multiprocessing's resource
tracker, Ray's local processes) start with nothing from the working folder on sys.path.
multiprocessing starts a child with `python -c ...`, which puts the working folder first
on the path before anything is imported: a `multiprocessing.py` there ran in every eval
worker. PYTHONSAFEPATH (Python 3.11) keeps it off, and the children inherit it."""

from __future__ import annotations

import os


def safe_path_for_children() -> None:
    """From now on, every Python process this one starts puts neither its working folder
    nor its script's folder first on sys.path (they import what this process imports:
    a spawned worker is then handed this process's own sys.path)."""
    os.environ["PYTHONSAFEPATH"] = "1"
