"""The one error of a user's file or option (no pydantic: modules that only raise it, such as
the archive checks, stay cheap to import)."""


class ScenarioError(ValueError):
    """A problem in a user's file or option, already phrased as one line for the user."""
