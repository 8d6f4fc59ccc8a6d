"""The few exception types users see.

Every message is one line that names the file or setting, the field and
what was expected, so that the CLI can print it as it is and exit 2.
"""


class FtlabError(Exception):
    """Base class of every error ftlab raises on purpose."""


class InputError(FtlabError, ValueError):
    """Bad user input: missing file, wrong column, impossible parameter."""


class NumericalError(FtlabError, ArithmeticError):
    """Numerical trouble detected (unstable time step, diverging energy,
    a fit that cannot identify a parameter); the message names the setting
    to change and a safe value where there is one."""


class FitError(NumericalError):
    """A fit that failed or cannot be trusted."""
