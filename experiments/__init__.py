"""Experiments, figures and the gradedge command line."""
