"""treehound.evaluation: judge a mission on many worlds (``treehound eval``).

Why: one episode says what the robot did once; a decision between two mission trees, or
the check that a change did not make the robot worse, needs success rates over many
worlds with error bars. This package reads a suite file (:mod:`.suite`), generates
reproducible worlds (:mod:`.worlds`), runs every episode isolated on a process pool or
on Ray (:mod:`.jobs`, :mod:`.backends`) and reports rates, intervals, comparisons and
plots (:mod:`.report`). All of it is SIMULATION tooling.
"""
