"""The runs: scans of a source through a detector, scored window by window.

The simulated 2-D run, the log run (and log detection) and the 3-D multi-beam run;
each returns a result object that the writers and figures read afterwards.
"""
