"""Studies as data on the harness (:mod:`benchmarks.harness`): each module holds its tasks, learners and
settings, and hands the harness its runs."""
