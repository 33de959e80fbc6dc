"""Exceptions that name a user's mistake; the CLI prints them as one line and exits with 2."""


class OctnetError(Exception):
    """Base class of errors caused by input (files, values), not by a bug."""


class MapFormatError(OctnetError, ValueError):
    """A map file or array is malformed."""


class DatasetError(OctnetError, ValueError):
    """A dataset folder, id list or trajectory file is malformed."""


class ModelFileError(OctnetError, ValueError):
    """A model file is missing, of another version, or inconsistent."""


class TrainingDivergedError(OctnetError, RuntimeError):
    """Training produced a non-finite loss; the weights were not kept."""
