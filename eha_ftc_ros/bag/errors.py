"""The one exception of the bag layer."""


class BagError(ValueError):
    """A bag cannot be written or read as asked; the message says why and what to do."""
