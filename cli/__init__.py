"""The ``fleet`` command line: ``run``, ``sweep``, ``report``, ``reproduce``, ``app``, ``params``.

It sits above every package of the simulator (agents <- model <- batch / analysis <- cli and app)
and only puts them together: ``cli.main`` reads the command line, ``cli.commands`` does each
command. Bad input prints one line on stderr and exits with status 2, without a traceback.
"""
