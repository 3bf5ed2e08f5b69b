"""Experiment scripts that regenerate the paper's figures from the framework's runs."""
