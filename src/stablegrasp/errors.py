"""The one exception type a user's mistake raises; the CLI prints its message and exits with 2."""


class UserError(Exception):
    """Bad input from a user (unknown set, malformed file, bad setting, corrupt checkpoint).

    The message is one line that names what is wrong and where; the CLI prints it without a traceback.
    """


class NothingFeasible(UserError):
    """No action on this heightmap is one the cell allows: every cell unknown or left no room by the
    fixtures (a target in a bin corner). A simulated episode ends there (the target is out of the
    cell's reach); anywhere else it is the user's one clear line."""
