"""groundplan's benchmarks: each module here registers cases with bench.harness, run by `groundplan bench`."""
