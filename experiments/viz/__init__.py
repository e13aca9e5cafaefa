"""Figures: the run figures, the paper's Figs. 3-12, their output options and the
worker pool that draws them.  Imported only by commands that draw.
"""
