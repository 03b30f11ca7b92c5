"""Running many models: the command line, sweeps (batch_run), results folders."""
