"""Benchmarks run by ``hatp bench ...``: each writes JSON (with machine info) and a markdown table."""
