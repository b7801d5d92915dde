"""The tremor-cosim command line and, with the [master] issue, the co-simulation master."""
