"""The speed suite: ``python -m benchmarks.speed {env,update,train,threads,spread,rnn,gpu}``, each command a
module of settings over one harness (:mod:`benchmarks.speed.harness`) that writes
``benchmarks/results/speed/<command>.json`` (and ``.png``).

Nothing is imported here: :mod:`benchmarks.speed.agilerl_maddpg` runs in AgileRL's own interpreter, where this
package's dependencies are not installed."""
