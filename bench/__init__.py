"""Benchmarks. Run them all with ``python -m bench``; each module also runs on its own."""
