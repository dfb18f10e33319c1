"""The one harness every study runs on: resumable runs (a grid of settings x seeds, each a directory whose
``result.json``, written atomically and last, marks it finished) trained by one loop, in this process, in
spawned processes or as Ray tasks (:mod:`~benchmarks.harness.runner`), finished runs packed into one file
per study (:mod:`~benchmarks.harness.archive`), paired evaluation on fixed episodes and seed-level
statistics (:mod:`~benchmarks.harness.evaluation`), and the command line the studies share
(:mod:`~benchmarks.harness.cli`).

A study (:mod:`benchmarks.studies`) is data: its tasks, its learners and its settings; it hands the harness
its runs and a function that trains one, and never writes a loop of its own. The paper reproduction
(:mod:`benchmarks.paper`) trains its runs on the same loop (its hour-long runs checkpoint within a run, in
their own training function), and reads and packs its runs and evaluates them with this harness.
"""
