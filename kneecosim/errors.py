"""The one errors module: what a user did wrong, and the exit status of each outcome.

A leaf (it imports nothing of kneecosim), so that every layer may raise :class:`UsageError`
without importing the app layer above it. The command line maps:

- 0 (:data:`EXIT_OK`): done (a run reached its stop time, or an FMU ended it normally);
- 1 (:data:`EXIT_FAILED`): a run failed or was interrupted (whole rows and a summary are kept);
- 2 (:data:`EXIT_USAGE`): bad input: :class:`UsageError` or a scenario's
  ``ScenarioError``, one line naming file, instance, variable and what is wrong;
- 3 (:data:`EXIT_INTERNAL`): anything else, a bug (``--debug`` shows the traceback).
"""

from __future__ import annotations

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERNAL = 0, 1, 2, 3


class UsageError(Exception):
    """Bad input from the user (an option, a file, a name): one line, exit status 2."""
