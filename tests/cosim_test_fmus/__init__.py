"""Small FMUs for testing and benchmarking the master (built by tests.cosim_test_fmus.build)."""
