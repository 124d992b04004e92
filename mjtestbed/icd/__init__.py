"""The Interface Control Document: the wire models (:mod:`.models`) and their fast codec
(:mod:`.fast`). The models' public names (their ``__all__``) are re-exported here."""

from mjtestbed.icd import models as _models
from mjtestbed.icd.models import *  # noqa: F403 (exactly the models' __all__, below)

__all__ = list(_models.__all__)
