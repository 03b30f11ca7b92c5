"""The ``fleet`` command line: ``run``, ``sweep``, ``report``, ``reproduce``, ``sensitivity``,
``study``, ``app``, ``control``, ``params``.

It sits above every package of the simulator (agents <- model <- control <- batch; model <- analysis;
cli and app on top) and only puts them together: ``cli.main`` reads the command line,
``cli.commands`` does each command but ``control``, ``cli.control`` runs the controller as a bridge
(``fleet control``), and ``cli.options`` reads what several commands share (parameter values,
``--set NAME=VALUE``, output files). Bad input prints one line on stderr and exits with status 2,
without a traceback.
"""
