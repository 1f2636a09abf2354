"""Training errors, in a module that imports nothing heavy: the entry point classifies them without loading Lightning."""


class NonFiniteLossError(RuntimeError):
    """A loss term became NaN or infinite; the message names the term, the epoch and the step."""
