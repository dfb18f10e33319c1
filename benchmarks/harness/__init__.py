"""The one harness every study runs on: resumable runs (a grid of settings x seeds, each a directory whose
``result.json``, written atomically and last, marks it finished), paired evaluation on fixed episodes, and
seed-level tables.

A study (:mod:`benchmarks.studies`) is data: its tasks, its learners and its settings; it hands the harness
its runs and a function that trains one, and never writes a loop of its own. The paper reproduction
(:mod:`benchmarks.paper`) keeps its own runner for now, which this harness is lifted from.
"""
