# Tests of this area: metabench_test(...) calls.
