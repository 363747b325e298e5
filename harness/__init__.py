"""fullcar harness: co-simulation master, systems, scenarios, metrics, plots and CLI."""
