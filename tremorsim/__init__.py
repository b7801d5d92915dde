"""tremorsim: the tremor-cosim application over the generic master (``orchestrator``): the
command line, the catalogue of the project's FMUs and shipped scenarios, the demo, the
thesis's studies, metrics, reports and plots."""
