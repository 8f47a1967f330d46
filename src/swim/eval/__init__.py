"""Benchmark runner, success statistics, plots and the HTML report of ``swim run``."""
