"""How suites are run: the runner (results and logs), logs, viewer, benchmarks, dashboard, studies, the CLI."""
