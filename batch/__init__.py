"""Running many models: experiments (TOML files and the runs they expand into), sweeps into
resumable results folders on local processes or Dask, and the sample of a sensitivity analysis.

``config`` reads TOML files; ``experiment`` checks an experiment and lists its runs; ``sweep`` runs
them (Mesa's ``batch_run``, one run at a time) into a results folder; ``executors`` decides where;
``sensitivity`` turns a sensitivity design into SALib's sample and its experiment. The shipped
experiment files are in ``experiments/``. The command line that drives them is ``cli``.
"""
