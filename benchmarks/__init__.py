"""Speed and paper-reproduction benchmarks; run them as modules from the repository root."""
