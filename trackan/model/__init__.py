"""Physical models: the drive plant of one track."""

from trackan.model.drive import DriveParams

__all__ = ["DriveParams"]
