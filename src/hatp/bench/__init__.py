"""Benchmarks behind ``hatp bench ...``: JSON (with machine info) plus a markdown table."""
