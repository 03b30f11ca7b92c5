"""The error every layer raises for input it cannot use.

A parameter out of range (``ParameterError``), a bad configuration or experiment file
(``batch.config.ConfigError``), a results folder that cannot be reported on
(``analysis.report.ReportError``): each is an ``InputError``, which says in one line what was wrong
and what is allowed. The command line prints it and exits with status 2, without a traceback.
"""


class InputError(ValueError):
    """Input the simulator cannot use; the message says what was wrong and what is allowed."""


class MesaVersionError(RuntimeError):
    """The installed Mesa is not the release ``model/mesa_adapter.py`` was written for."""
