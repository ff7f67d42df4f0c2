"""grainlab's Python client: ``Client(url, token)`` returns studies as dicts and results as xarray."""

from .api import ApiError, CalibrationResult, Client, GrainlabError, ServerError, StudyFailed, WaitTimeout

__all__ = ["ApiError", "CalibrationResult", "Client", "GrainlabError", "ServerError", "StudyFailed", "WaitTimeout"]
