"""Speed checks of the recurrent update: ``python -m benchmarks.speed rnn`` (GRU against LSTM, compiled
against eager, against main, on CPU) and ``python -m benchmarks.speed gpu`` (CUDA against CPU, a short CUDA
training, save on GPU / load on CPU); each writes JSON (and ``rnn`` a PNG) to ``benchmarks/results``."""
