"""The generic co-simulation master: scenarios (TOML, SSP), FMI 2.0/3.0 connections, the
stepping loop with real-time pacing, the recorder and FMU information. It knows FMI and
scenarios, nothing of the application whose FMUs it runs (names resolve through a
``Catalogue`` the application lends, see ``orchestrator.scenario``)."""
