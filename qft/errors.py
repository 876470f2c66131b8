"""Exception hierarchy of qft.

Every expected failure raises a subclass of :class:`QFTError`; the CLI turns
them into a one-line message and exit code 2 (bad input) without a traceback.
"""


class QFTError(Exception):
    """Base class of every error qft raises on purpose."""


class SpecError(QFTError, ValueError):
    """A spec file or argument is malformed.

    ``problems`` lists every problem found, each already naming its key path.
    """

    def __init__(self, problems):
        if isinstance(problems, str):
            problems = [problems]
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


class ExpressionError(SpecError):
    """An expression could not be parsed or evaluated."""


class DesignNotFoundError(QFTError):
    """An automatic search ended without a design: not bad input (the CLI exits 1, not 2).

    The message says how long the search ran and what the best shape misses;
    it never claims that the structure is infeasible (only a certified search
    could prove that).
    """


class ExportError(QFTError):
    """The design cannot be exported as asked (the message says why)."""
