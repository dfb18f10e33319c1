"""Reproduction of the experiments of Wang, Everett and How (2019), R-MADDPG, on the arrival task.

``python -m benchmarks.paper EXPERIMENT --seeds 4 --episodes N --out benchmarks/results [--quick] [--jobs J]
[--ray [ADDRESS]]``

* ``observability``: MADDPG, MADDPG on 4 stacked frames, recurrent actor, recurrent critic and R-MADDPG,
  under full and partial observation (20 messages) -- the paper's Figure 2;
* ``maddpg-budget``: MADDPG with 20, 50, 100 and 200 messages against R-MADDPG with 20 -- Figure 3;
* ``rmaddpg-budget``: R-MADDPG with 0, 2, 4, 10, 20, 50 and 100 messages -- Figure 4;
* ``buffer``: R-MADDPG replaying whole episodes, or 25-step sequences from stored or zero states, or
  from stored states with a 10-step burn-in;
* ``examples``: greedy episodes of R-MADDPG trained with 50 messages, messages marked -- Figure 5;
* ``authors-bug``: the four learners with and without the authors' observation shift, authors' reward;
* ``decisive``: the four learners (partial) and a full-observation MADDPG, authors' reward, 6,400 episodes,
  batches of 64 episodes, one update per episode;
* ``decisive-delay2``: the decisive settings with the fixed-point probe's best setting (policy delay 2):
  MADDPG under full observation and the recurrent actor under partial;
* ``decisive-state``: the decisive settings with critics that see the env's state, under partial
  observation: R-MADDPG with GRU cells and the recurrent actor with a state MLP critic;
* ``n-agents``: MADDPG and the recurrent critic with 3 and 4 agents, authors' reward;
* ``all``: the three experiments of the paper, then its examples; ``report``: redraw only;
  ``references``: the scripted teams with 2-4 agents and the radial model's bounds
  (:mod:`benchmarks.paper.bounds`).

Every run trains in resumable chunks (:mod:`benchmarks.paper.training`) and writes SB3's ``progress.csv``,
``config.json``, ``model.zip``, the paired evaluation (:mod:`benchmarks.harness.evaluation`) and, last,
``result.json``; a second invocation skips the runs whose ``result.json`` exists and resumes the others
from their last checkpoint. Figures (PNG) and ``results.md`` are drawn
from the finished runs after every invocation (:mod:`benchmarks.paper.plots`). ``--ray`` trains the runs
as Ray tasks, on a Ray started in the command or on a cluster (:func:`benchmarks.paper.training.sweep`).

The paper's settings (batches of 256 episodes, one update per episode, ~15k episodes) take hours per run
on a small CPU; :data:`~benchmarks.paper.experiments.DEFAULT_SETTINGS` are the scaled-down ones chosen by a
pilot, recorded next to the paper's in every config and in the table.
"""
