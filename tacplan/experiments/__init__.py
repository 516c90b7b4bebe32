"""Experiments: trial metrics (``metrics``), and later campaigns, statistics and reports."""
