"""User-facing errors: one line that names the file, key or value at fault.

The CLI catches :class:`TexrelError`, and ``OSError`` from files and folders
it reads or writes, prints the message on one line and exits with status 2;
every other exception is a bug and keeps its traceback.
"""

__all__ = ["ConfigError", "TexrelError"]


class TexrelError(ValueError):
    """Bad input given to texrel: a file, an argument or an array."""


class ConfigError(TexrelError):
    """A configuration file holds a bad value.

    Parameters
    ----------
    file : str
        Path of the file, as the user gave it.
    key : str
        Key path inside the file, e.g. ``heads[1].kinect.fx``; empty for the
        whole file.
    message : str
        What is wrong, including the bad value.
    """

    def __init__(self, file: str, key: str, message: str):
        self.file, self.key, self.message = str(file), key, message
        where = f"{self.file}: {key}" if key else self.file
        super().__init__(f"{where}: {message}")
