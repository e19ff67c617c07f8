"""The build's one error class."""


class BuildError(RuntimeError):
    """A problem the user can fix (missing compiler, missing fmpy, bad table)."""
